"""The ``[tune]`` section of a scenario file: what one seed of ``pf-gym tune`` draws.

Registered with the harness's schema (:func:`pf_gym.bench.run.scenario.register_section`)
when :mod:`pf_gym.bench.tune` is imported; ``bench`` and ``reproduce`` ignore it::

    [tune]
    description = "..."          # e.g. study 1, whose episodes are the same for every seed
    env = {...}                  # updates [env] ([[tune.env.disturbances]]: random ones)
    starts = [...]               # replaces [[starts]] ([[tune.starts]] tables)
"""

from __future__ import annotations

from pf_gym.bench.run import schema
from pf_gym.bench.run.scenario import check_env_table, check_start, from_dict, register_section

TUNE_KEYS = ("description", "env", "starts")


def _check_tune(value, data, where: str) -> dict:
    t = dict(schema.table(value, where))
    schema.unknown(t, TUNE_KEYS, where)
    if not isinstance(t.get("description", ""), str):
        raise ValueError(f"{where} description must be a string")
    if "env" in t:
        t["env"] = check_env_table(t["env"], f"{where} env")
    if "starts" in t:
        if not isinstance(t["starts"], list) or not t["starts"]:
            raise ValueError(f"{where} starts must be a non-empty array of tables")
        for i, s in enumerate(t["starts"]):
            check_start(s, f"{where} starts[{i}]")
    return t


def tune_section(scenario) -> dict:
    """The scenario's ``[tune]`` table (``{}`` when it has none)."""
    return scenario.sections.get("tune", {})


def tuning_of(scenario):
    """The scenario ``pf-gym tune`` runs: ``[env]`` updated by ``[tune] env``, the starts replaced by
    ``[tune] starts`` (when given), without the ``[tune]`` table; ``scenario`` as it is without one."""
    t = tune_section(scenario)
    if not t:
        return scenario
    d = scenario.to_dict()
    d.pop("tune")
    d["env"].update(schema.plain_copy(t.get("env", {})))
    if "starts" in t:
        d["starts"] = schema.plain_copy(t["starts"])
        for v in d["variants"]:
            v.pop("starts", None)  # the variants' start names are those of [[starts]]
    return from_dict(d, f"{scenario.source} [tune]")


register_section("tune", _check_tune, check=tuning_of)  # check: a bad [tune] value fails when the file is loaded
