"""Benchmark harness: scenarios, batched episodes, metrics, figures and the paper's claims.

* :mod:`~pf_gym.bench.scenarios` -- TOML scenario files (``load_scenario``), validated on load;
  :mod:`~pf_gym.bench.reftables` their ``[env.reference]`` tables;
* :mod:`~pf_gym.bench.controllers` -- controller specs (built-ins, ``module:attr``, ``file.py:attr``,
  entry points, saved models): ``resolve``, ``check`` before any episode, ``describe`` (provenance), ``tunable_of``;
  :mod:`~pf_gym.bench.selection` ``--controllers`` / ``--param``;
* :mod:`~pf_gym.bench.episodes` -- ``run_batch``: all seeds/starts of one controller as one compiled batch
  (:mod:`~pf_gym.bench.predictor`, :mod:`~pf_gym.bench.recorder`);
* :mod:`~pf_gym.bench.metrics`, :mod:`~pf_gym.bench.accumulator` -- per-episode metrics at the full control rate
  (:mod:`~pf_gym.bench.contour`: contour and lag errors); :mod:`~pf_gym.bench.metric_info` their units and
  frame invariance;
* :mod:`~pf_gym.bench.runner` -- ``run_scenario``: the episodes in chunks on a backend
  (:mod:`~pf_gym.bench.backends`: in-process, a process pool, Ray; a chunk whose worker died is run again),
  every chunk appended to the run's journal as it arrives (:mod:`~pf_gym.bench.journal`);
  :mod:`~pf_gym.bench.preflight` every start checked and the kernels compiled before the first episode;
  :mod:`~pf_gym.bench.signals` Ctrl-C / SIGTERM / SIGHUP, results written whole, workers that die with their parent;
* :mod:`~pf_gym.stats`, :mod:`~pf_gym.bench.report` -- aggregation and the metrics table;
* :mod:`~pf_gym.bench.claims`, :mod:`~pf_gym.bench.figures` -- the six claims, Fig. 1 / Fig. 2 analogs;
* :mod:`~pf_gym.bench.checks`, :mod:`~pf_gym.bench.invariance` -- the design checks that catch a wrong
  controller (error dynamics, designed convergence, origin sensitivity, frame invariance);
  :mod:`~pf_gym.bench.moved` -- a reference and starts moved by a rigid motion;
* :mod:`~pf_gym.bench.results` -- the files of a run (``save_run``; :mod:`~pf_gym.bench.record` what
  results.json records; :mod:`~pf_gym.bench.io` atomic writes and output folders of one run each),
  :mod:`~pf_gym.bench.rerun` -- re-running it and comparing bit for bit;
* :mod:`~pf_gym.bench.montecarlo` -- random starts with a Wilson interval; :mod:`~pf_gym.bench.basin` the
  basin-of-attraction map (``--map``);
* :mod:`~pf_gym.bench.tune` -- ``pf-gym tune``: equal tuning effort (optuna studies, ``prepare``, ``evaluate``,
  ``tune``), :mod:`~pf_gym.bench.tune_space` the search spaces, :mod:`~pf_gym.bench.tune_report` its files,
  :mod:`~pf_gym.bench.tuned` reading ``tuned.json`` (``load_tuned``) for ``bench --tuned``;
* :mod:`~pf_gym.bench.suite` -- ``pf-gym suite``: the named tasks (:mod:`~pf_gym.bench.task`, ``tasks/*.toml``)
  for a list of controllers, the time-optimal bound per episode and its check (:mod:`~pf_gym.bench.bounds`),
  the leaderboard (:mod:`~pf_gym.bench.leaderboard`) and its figures (:mod:`~pf_gym.bench.suite_figures`);
* :mod:`~pf_gym.bench.speed` (+ :mod:`~pf_gym.bench.speed_harness`) -- ``pf-gym speed``;
* :mod:`~pf_gym.model.score` -- the composite score.

Nothing heavy is imported here; the ``pf-gym`` command line (:mod:`pf_gym.cli`) drives it all.
"""
