"""The model: the Manager Classifier Network (docs/spec.md §6), its parts and configs, its
checkpoints, and the detectors evaluation, teach and navigation load (`WindowScorer`).

- `config`: `MCNConfig` and the presets of the paper's studies (no torch).
- `mcn`: the network (`MCN`, `build_model`); `extractor`, `distances`, `differentiator`,
  `naive`: its parts; `channels`: channel counts of models and drives.
- `checkpoint`: checkpoints as data (format version 1).
- `detector`: the `WindowScorer` protocol; `mcn_scorer`: a checkpoint as one
  (`load_scorer`); `ensemble`: several as one (`load_any_scorer`).

Importing this package loads no torch; the functions that need it import it.
"""
