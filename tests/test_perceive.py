"""``taric perceive``: one real perception step on an image file, annotated PNG and JSON out."""

import json

import numpy as np
import pytest
from PIL import Image

from taric.perceive import perceive_image
from test_vlm import ScriptedVLM


@pytest.fixture
def image_file(tmp_path):
    rgb = np.full((240, 320, 3), 90, dtype=np.uint8)
    rgb[150:, :] = (80, 160, 60)  # grass
    path = tmp_path / "view.png"
    Image.fromarray(rgb).save(path)
    return path


def test_perceive_image_writes_annotated_png_and_json(image_file, tmp_path) -> None:
    coarse = [0.05] * 6
    coarse[0] = 0.9
    mid = [0.05] * 24
    mid[0] = 0.9
    fine = [0.05] * 96
    fine[1] = 0.9  # goal in fine tile (row 0, col 1) of the region
    replies = [
        json.dumps({"goal": "red library entrance", "exploration": "path along the lawn"}),
        json.dumps({"scores": [0.9, 0.6, 0.2, 0.1]}),
        json.dumps({"coarse": coarse, "mid": mid, "fine": fine}),
        json.dumps({"scores": [0.9] * 5 + [0.2] * 5}),
    ]
    backend = ScriptedVLM(replies)
    out = tmp_path / "out"
    report = perceive_image(
        image_file, "Go to the red library entrance. Follow the lawn.", backend, out_dir=out
    )
    assert report.phrases.goal == "red library entrance"
    assert report.guidance.visible
    region = report.result.region  # strips 0 and 1: the left half
    np.testing.assert_allclose(region, [0.0, 0.0, 160.0, 240.0])
    tile_w, tile_h = 160.0 / 12, 240.0 / 8
    np.testing.assert_allclose(report.guidance.focus_px, [1.5 * tile_w, 0.5 * tile_h])
    assert report.guidance.traversable.tolist() == [True] * 5 + [False] * 5
    image = Image.open(report.image_path)
    assert image.size == (320, 240)
    assert np.abs(np.asarray(image, dtype=int) - 90).max() > 50  # something was drawn
    data = json.loads(report.json_path.read_text())
    assert data["visible"] is True and data["stats"]["calls"] == 4
    assert "goal visible:       True" in report.summary()


def test_perceive_image_degrades_on_a_failing_model(image_file, tmp_path) -> None:
    backend = ScriptedVLM([RuntimeError("down")] * 4)
    report = perceive_image(image_file, "Go to the red library entrance.", backend, out_dir=tmp_path)
    assert report.result.failures == ("exploration", "goal", "sectors")
    assert report.phrases.goal == "red library entrance"  # the rule-based split
    assert report.image_path.exists()


def test_perceive_image_rejects_missing_file(tmp_path) -> None:
    with pytest.raises(ValueError, match="image not found"):
        perceive_image(tmp_path / "nope.png", "Go to the gate.", ScriptedVLM([]), out_dir=tmp_path)


def test_cli_perceive_against_a_local_chat_server(image_file, tmp_path, capsys) -> None:
    from taric.cli import main
    from test_openai_backend import ChatServer

    server = ChatServer().start()
    try:
        out = tmp_path / "cli"
        argv = [
            "perceive",
            str(image_file),
            "--instruction",
            "Go to the red library entrance. Follow the lawn.",
            "--vlm",
            "openai",
            "--base-url",
            server.url,
            "--model",
            "Qwen/Qwen3-VL-4B-Instruct",
            "--api-key",
            "sk-test",
            "--out",
            str(out),
        ]
        assert main(argv) == 0
    finally:
        server.stop()
    printed = capsys.readouterr().out
    assert "goal phrase:        red library entrance" in printed
    assert "sector scores:      [0.9, 0.9" in printed
    assert (out / "perception.png").exists()
    assert json.loads((out / "perception.json").read_text())["stats"]["calls"] == 4
    assert len(server.requests) == 4


def test_cli_perceive_requires_model_flags(image_file, tmp_path) -> None:
    from taric.cli import main

    with pytest.raises(SystemExit, match="--base-url"):
        main(
            [
                "perceive",
                str(image_file),
                "--instruction",
                "Go to the gate.",
                "--vlm",
                "openai",
                "--model",
                "m",
                "--out",
                str(tmp_path),
            ]
        )
