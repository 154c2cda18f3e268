"""The model layer: what the plant and its task are, independent of any env or controller.

* :mod:`pf_gym.model.references` -- geometric references Γ (eq. 3) and their interpolation table;
* :mod:`pf_gym.model.dynamics` -- the state layout and the augmented dynamics (eq. 4), compiled RK4;
* :mod:`pf_gym.model.errors` -- state ↔ dual-quaternion error (Model 1) and the transverse distance;
* :mod:`pf_gym.model.disturbances` -- typed disturbance specs and their kernel rows;
* :mod:`pf_gym.model.plant` -- the typed, frozen nominal plant that controllers read;
* :mod:`pf_gym.model.score` -- the composite score of an episode.
"""
