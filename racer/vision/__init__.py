"""Seeing gates: GateNet (training in torch, serving through ONNX), pre-processing, data sets
and evaluation. Only racer.vision.gatenet and racer.vision.train import torch."""
