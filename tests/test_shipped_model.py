"""The shipped lite GateNet: on rendered test environments and on the real AIRR images.

The real-gate images (../shared/eval/real-gates) are for evaluation only; the test skips when
they are absent. Floors here guard against regressions of the shipped file; the figures the
model card reports come from `racer eval gatenet` on the full sets.
"""

from pathlib import Path

import pytest

from racer.training.dataset import make_dataset
from racer.training.evaluate import evaluate
from racer.vision.runtime import DEFAULT_CPU_MODEL, DEFAULT_MODEL, LITE_MODEL, GateNetRuntime

REAL_GATES = Path(__file__).resolve().parents[2] / "shared" / "eval" / "real-gates"


@pytest.fixture(scope="module")
def runtime():
    """Version 4, the plain lite U-Net (still shipped beside the default)."""
    return GateNetRuntime(LITE_MODEL)


def test_shipped_model_is_the_lite_config(runtime):
    assert runtime.config is not None and runtime.config.name == "lite"
    assert runtime.input_size_px == runtime.config.input_size_px
    assert (DEFAULT_MODEL.parent / "README.md").exists()
    assert GateNetRuntime(DEFAULT_MODEL).config.name == "lite-effnet-224"  # what flies by default


def test_segments_gates_in_unseen_test_environments(runtime, tmp_path):
    # block 1: every tenth sample is a test-environment sample; a seed never used for training
    make_dataset(tmp_path, 200, seed=4242, block=1, data_format=3)  # the flat look version 4 learnt
    result = evaluate(runtime, tmp_path, "test")
    assert result.n_images == 20
    assert result.mean_iou >= 0.70


@pytest.mark.skipif(not REAL_GATES.is_dir(), reason="../shared/eval/real-gates is not here")
def test_real_gate_images_evaluate(runtime):
    result = evaluate(runtime, REAL_GATES)
    assert result.n_images == 50
    assert all(0.0 <= p["iou"] <= 1.0 for p in result.per_image)
    assert result.mean_iou >= 0.30


EFFNET_MODEL = DEFAULT_MODEL


def test_the_pretrained_encoder_model_file():
    rt = GateNetRuntime(EFFNET_MODEL)
    assert rt.config is not None and rt.config.name == "lite-effnet-224" and rt.config.encoder == "efficientnet-lite0"
    assert rt.input_size_px == 224
    assert rt.config.mask_shows == "face"  # version 9: trained on format 6, whose masks are the face's band


@pytest.mark.parametrize("data_format", [5, 6])
def test_the_default_model_segments_the_unseen_halls_of_formats_5_and_6(tmp_path, data_format):
    make_dataset(tmp_path, 200, seed=4242, block=10, data_format=data_format)  # two blocks of test halls (20 scenes to build, not 200)
    for rt in (GateNetRuntime(EFFNET_MODEL), GateNetRuntime(DEFAULT_CPU_MODEL)):  # the float file and its int8 quantisation
        result = evaluate(rt, tmp_path, "test")
        assert result.n_images == 20
        # these 20 images (format 7's test images are format 6's): version 9 format 5 0.880
        # float and int8; format 6 (the real boards' navy) 0.864 float, 0.863 int8 (version 8:
        # 0.821), where version 6, trained on format 5's blue boards, scored 0.534
        assert result.mean_iou >= 0.75, rt.path


@pytest.mark.skipif(not REAL_GATES.is_dir(), reason="../shared/eval/real-gates is not here")
def test_the_pretrained_encoder_model_on_real_gates():
    # floors under what version 9 measured (mean IoU 0.652; through snake-gate 71.5 % of the
    # inner corners valid, median 5.5 px, 46.2 % within 5 px), above version 6's 0.535, 47.5 %,
    # 7.3 px and 36.8 %. The int8 file's own floors: its integer kernels differ by CPU, and on an
    # AMD EPYC with AVX2 and no VNNI it measures 0.636, 67.0 %, 5.75 px, 42.5 % (onnxruntime
    # 1.22 to 1.32 alike; where it was made, 0.649, 71.5 %, 5.0 px, 49.7 %); the float file's
    # figures are the same on both
    from racer.vision.real_corners import evaluate_pipeline

    for rt, iou, valid, within in ((GateNetRuntime(EFFNET_MODEL), 0.63, 68, 42), (GateNetRuntime(DEFAULT_CPU_MODEL), 0.62, 64, 40)):
        assert evaluate(rt, REAL_GATES).mean_iou >= iou, rt.path
        d = evaluate_pipeline(REAL_GATES, rt)["gatenet"]
        assert d["corners_valid_pct"] >= valid and d["median_px"] <= 6.5 and d["within_5px_pct"] >= within, (rt.path, d)
