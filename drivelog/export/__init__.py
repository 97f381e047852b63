"""Export stage: trained models and files for other tools (the vehicle's ONNX graphs).

- `drivelog export onnx` / `export_onnx`: the detector (single or ensemble) and the task networks
  as ONNX graphs plus safetensors weights and their configs (`onnx`), run on the car by
  `drivelog.runtime`.
- `drivelog export lerobot` / `export_lerobot`: a labelled dataset as a LeRobot v3.0 dataset
  (`lerobot`).

Importing this package loads no torch; the functions that need it import it.
"""
