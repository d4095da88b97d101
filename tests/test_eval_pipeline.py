"""`racer eval pipeline` and `racer eval gatenet --by scale`: scored exactly on synthetic folders
whose corners are known, and on the real AIRR images when they are here."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from racer.cli import main
from racer.training.evaluate import by_scale, gate_height_px, scale_bin
from racer.vision.real_corners import evaluate_corners, evaluate_pipeline, gatenet_masks, hand_mask
from racer.vision.runtime import DEFAULT_MODEL, GateNetRuntime

REAL_GATES = Path(__file__).resolve().parents[2] / "shared" / "eval" / "real-gates"


def _gate_mask(shape, outer, inner):
    """A gate frame: the band between two axis-aligned squares (x0, y0, x1, y1), 255 on the board."""
    m = np.zeros(shape, np.uint8)
    cv2.rectangle(m, outer[:2], (outer[2] - 1, outer[3] - 1), 255, -1)
    cv2.rectangle(m, inner[:2], (inner[2] - 1, inner[3] - 1), 0, -1)
    return m


def _inner_corners(inner):
    """The inner opening's corners TL, TR, BR, BL, on the board's last pixels (as labelled)."""
    x0, y0, x1, y1 = inner
    return [(x0 - 1, y0 - 1), (x1, y0 - 1), (x1, y1), (x0 - 1, y1)]


def _folder(tmp_path, offset_px=10.0):
    """Three images: a gate labelled where it is, one labelled `offset_px` to the right of
    where it is, and one with no gate at all (labelled, so it counts and is missed)."""
    (tmp_path / "images").mkdir(parents=True)
    (tmp_path / "masks").mkdir()
    rows = []
    cases = [("img_1.png", (60, 60, 300, 300), (110, 110, 250, 250), 0.0),
             ("img_2.png", (40, 80, 240, 280), (80, 120, 200, 240), offset_px),
             ("img_3.png", None, (100, 100, 200, 200), 0.0)]
    for name, outer, inner, dx in cases:
        mask = _gate_mask((360, 360), outer, inner) if outer else np.zeros((360, 360), np.uint8)
        cv2.imwrite(str(tmp_path / "masks" / name.replace("img_", "mask_")), mask)
        cv2.imwrite(str(tmp_path / "images" / name), cv2.merge([mask, mask // 2, mask // 4]))
        rows.append(",".join([name] + [f"{v:g}" for x, y in _inner_corners(inner) for v in (x + dx, y)]))
    (tmp_path / "corners.csv").write_text("\n".join(rows) + "\n")
    return tmp_path


def test_corner_scores_on_known_corners_are_exact(tmp_path):
    r = evaluate_corners(_folder(tmp_path), hand_mask)
    d = r.to_dict()
    assert (d["images"], d["found"], d["matched"], d["corners"]) == (3, 2, 2, 8)
    assert d["corners_valid_pct"] == pytest.approx(100 * 8 / 12)
    e = np.asarray(r.errors_px)
    # the first gate's corners where labelled (within a pixel), the second's 10 px off
    assert (np.sort(e)[:4] <= 1.0).all()
    assert np.sort(e)[4:] == pytest.approx(10.0, abs=1.0)
    assert d["within_5px_pct"] == pytest.approx(50.0)


def test_corner_scores_follow_the_label_offset(tmp_path):
    near = evaluate_corners(_folder(tmp_path / "a", offset_px=3.0), hand_mask).to_dict()
    far = evaluate_corners(_folder(tmp_path / "b", offset_px=30.0), hand_mask).to_dict()
    assert near["within_5px_pct"] == pytest.approx(100.0)
    assert far["within_5px_pct"] == pytest.approx(50.0)
    assert far["p75_px"] == pytest.approx(30.0, abs=1.0)


def test_a_labelled_image_that_cannot_be_read_is_a_clear_error(tmp_path):
    folder = _folder(tmp_path)
    (folder / "masks" / "mask_2.png").write_bytes(b"not a png")
    res = CliRunner().invoke(main, ["eval", "pipeline", "--data", str(folder)])
    assert res.exit_code == 2
    assert "img_2.png" in res.output and "not a readable image" in res.output
    (folder / "corners.csv").write_text("")
    res = CliRunner().invoke(main, ["eval", "pipeline", "--data", str(folder)])
    assert res.exit_code == 2 and "no labelled gate" in res.output


def test_gatenet_masks_keep_the_image_size(tmp_path):
    folder = _folder(tmp_path)
    narrow = cv2.imread(str(folder / "images" / "img_1.png"))[:, 20:335]  # 315 wide, as some real images
    cv2.imwrite(str(folder / "images" / "img_1.png"), narrow)
    mask = gatenet_masks(GateNetRuntime(DEFAULT_MODEL))(folder / "images" / "img_1.png")
    assert mask.shape == (360, 315) and mask.dtype == np.uint8


def test_eval_pipeline_command_reports_both_mask_sources(tmp_path):
    folder = _folder(tmp_path)
    res = CliRunner().invoke(main, ["eval", "pipeline", "--data", str(folder), "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["hand_masks"]["corners_valid_pct"] == pytest.approx(100 * 8 / 12)
    assert d["gatenet"]["images"] == 3
    res = CliRunner().invoke(main, ["eval", "pipeline", "--data", str(folder)])
    assert res.exit_code == 0 and "hand_masks" in res.output and "median px" in res.output


def test_scale_bins_of_gate_heights():
    m = np.zeros((360, 360), bool)
    assert gate_height_px(m) == 0 and scale_bin(0) == "no gate"
    m[10:40, 10:20] = True  # a small gate, 30 px tall
    m[100:300, 100:110] = True  # the largest, 200 px tall
    assert gate_height_px(m) == 200
    assert [scale_bin(h) for h in (1, 44, 45, 89, 90, 179, 180, 360)] == ["0-45 px", "0-45 px", "45-90 px", "45-90 px", "90-180 px", "90-180 px", ">=180 px", ">=180 px"]
    rows = by_scale([{"iou": 0.2, "gate_px": 50}, {"iou": 0.4, "gate_px": 60}, {"iou": 1.0, "gate_px": 0}, {"iou": 0.9, "gate_px": 200}])
    assert rows == [{"scale": "no gate", "n_images": 1, "mean_iou": 1.0}, {"scale": "45-90 px", "n_images": 2, "mean_iou": pytest.approx(0.3)},
                    {"scale": ">=180 px", "n_images": 1, "mean_iou": 0.9}]


def test_eval_gatenet_by_scale_prints_the_bins(tmp_path):
    folder = _folder(tmp_path)
    res = CliRunner().invoke(main, ["eval", "gatenet", "--data", str(folder), "--by", "scale"])
    assert res.exit_code == 0, res.output
    assert "no gate" in res.output and ">=180 px" in res.output


@pytest.mark.skipif(not REAL_GATES.is_dir(), reason="../shared/eval/real-gates is not here")
def test_pipeline_on_the_real_gate_images():
    # a floor a little under the float file's measured figure (version 9: 71.5 % valid, int8 71.5 %);
    # the hand-made masks measure the corner finder alone (100 % valid, 1.4 px)
    d = evaluate_pipeline(REAL_GATES, GateNetRuntime(DEFAULT_MODEL))
    print("eval pipeline on the real gates:", json.dumps(d))
    assert d["gatenet"]["images"] == 50 and d["hand_masks"]["images"] == 50
    assert d["hand_masks"]["corners_valid_pct"] >= 95 and d["hand_masks"]["median_px"] <= 2.0
    assert d["gatenet"]["corners_valid_pct"] >= 68


def test_feature_study_tables_have_every_setting():
    from racer.training.features import SCALES, TRANSPARENCIES, VARIANTS, study

    r = study(GateNetRuntime(DEFAULT_MODEL), per_cell=1)
    grid = np.asarray(r["iou_by_scale_and_transparency"])
    assert grid.shape == (len(SCALES), len(TRANSPARENCIES)) and ((grid >= 0) & (grid <= 1)).all()
    assert set(r["iou_by_variant_and_scale"]) == set(VARIANTS)
    # a gate filling the frame head-on is found (the shipped v4 measured 0.97 there on 6 views a setting)
    assert grid[-1, 0] > 0.8 and r["iou_by_variant_and_scale"]["AIRR print"][-1] == pytest.approx(grid[-1, 0])
