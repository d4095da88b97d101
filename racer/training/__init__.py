"""Tools that make GateNet, apart from the flight-time vision code: rendered data sets,
augmentation, the torch network and its training, ONNX export, evaluation. Only gatenet, train
and export import torch; flying never imports this package."""
