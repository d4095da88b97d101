"""The shipped lite GateNet: on rendered test environments and on the real AIRR images.

The real-gate images (../shared/eval/real-gates) are for evaluation only; the test skips when
they are absent. Floors here guard against regressions of the shipped file; the figures the
model card reports come from `racer eval gatenet` on the full sets.
"""

from pathlib import Path

import pytest

from racer.training.dataset import make_dataset
from racer.training.evaluate import evaluate
from racer.vision.runtime import DEFAULT_MODEL, GateNetRuntime

REAL_GATES = Path(__file__).resolve().parents[2] / "shared" / "eval" / "real-gates"


@pytest.fixture(scope="module")
def runtime():
    return GateNetRuntime(DEFAULT_MODEL)


def test_shipped_model_is_the_lite_config(runtime):
    assert runtime.config is not None and runtime.config.name == "lite"
    assert runtime.input_size_px == runtime.config.input_size_px
    assert (DEFAULT_MODEL.parent / "README.md").exists()


def test_segments_gates_in_unseen_test_environments(runtime, tmp_path):
    # block 1: every tenth sample is a test-environment sample; a seed never used for training
    make_dataset(tmp_path, 200, seed=4242, block=1)
    result = evaluate(runtime, tmp_path, "test")
    assert result.n_images == 20
    assert result.mean_iou >= 0.70


@pytest.mark.skipif(not REAL_GATES.is_dir(), reason="../shared/eval/real-gates is not here")
def test_real_gate_images_evaluate(runtime):
    result = evaluate(runtime, REAL_GATES)
    assert result.n_images == 50
    assert all(0.0 <= p["iou"] <= 1.0 for p in result.per_image)
    assert result.mean_iou >= 0.30
