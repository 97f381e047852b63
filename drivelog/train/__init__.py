"""Training: the MCN's training loop and what only training needs.

- `training`: ``train_mcn`` / ``train_on_batches``, the loop; `batches` (a step's input),
  `step` (one optimizer step), `validation` (the pair split's loss, accuracy, AUROC),
  `epochs` (what a run records), `run_state` (start, resume, checkpoints of a run).
- `core`: what both training loops share, this one and the task networks'
  (`drivelog.navigate.steer_training`): the run folder, timings, device, precision, seeds,
  the metrics log and the curve.
- `config`: `TrainConfig` (the model's is `drivelog.model.config.MCNConfig`).
- `distributed`, `pair_dataset`: training under torchrun; `views`: two-camera views.
- `oneshot_val`: validation by the one-shot test; `ensemble`: K members; `study`: a grid of
  configurations trained and then evaluated.

The model itself is `drivelog.model`, its evaluation `drivelog.evaluate`.
"""
