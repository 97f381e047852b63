"""Evaluation: teach a memory from one drive, test a detector on another, score it.

- `teach`: a teach run -> the memory queue (docs/spec.md §7); `sections`: where teach,
  eval and repeat take a drive's sections.
- `one_shot`: the open-loop one-shot test and the queue replay (docs/spec.md §7, §8);
  `metric`: its score (§8); `trigger`: the 5-frame trigger rule (§7); `progress_gate`:
  where the live drive is along the taught section.
- `stream`: section-end detection one camera frame at a time (the navigator's loop).
- `table`, `plots`: many detectors on many (teach, repeat) pairs, `drivelog eval`'s
  results and figures; `seqslam`: the training-free baseline.

Evaluation needs a trained model (`drivelog.model`), never the training loop: a study,
which trains and then evaluates, is `drivelog.train.study`.
"""
