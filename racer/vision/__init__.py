"""Flight-time vision: GateNet served through ONNX (config, pre-processing, runtime), the
corner finder, the gate-prior and PnP. Never imports torch or the simulator."""
