"""The paper's figures, one command: every image is written and the page renders them in a real browser."""

import re
import shutil
import subprocess

import pytest

from microwalk_ros.cli.main import main
from microwalk_ros.studies.facts import evaluate
from microwalk_ros.studies.figures import page

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
EXPECTED = {
    "fig07_08_body_bounce_30mm.png",
    "fig09_frequency.png",
    "fig10_voltage.png",
    "fig11_payload.png",
    "fig12_ratio.png",
    "fig13_contact.png",
    "foot_paths.png",
}


def _rendered(index, tmp_path) -> str:
    """What the page's own script says, in headless chromium, once it has loaded: ``loaded N`` or ``broken ...``."""
    if CHROMIUM is None:
        pytest.skip("no chromium on this machine (Debian: apt-get install chromium)")
    dom = subprocess.run(
        [
            CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=10000", "--dump-dom", index.as_uri(),
        ],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    found = re.search(r'data-images="([^"]*)"', dom)
    assert found, dom[:500]
    return found.group(1)


@pytest.mark.slow
def test_figures_writes_every_image_and_the_page_shows_them_all(tmp_path, capsys):
    out = tmp_path / "figures"
    assert main(["figures", "--out", str(out), "--mc", "1", "--duration", "1.0", "--no-checks"]) == 0
    assert {p.name for p in out.glob("*.png")} == EXPECTED
    assert all((out / name).stat().st_size > 10_000 for name in EXPECTED)
    assert _rendered(out / "index.html", tmp_path) == f"loaded {len(EXPECTED)}"
    # a missing image is reported by the page itself, not rendered silently
    (out / "fig10_voltage.png").unlink()
    assert _rendered(out / "index.html", tmp_path) == "broken fig10_voltage.png"


def test_the_page_lists_each_check_with_its_role_and_verdict(tmp_path):
    outcomes = evaluate(["yz_motion_ratio_80mm", "unloaded_feet_in_contact"])
    text = page([], outcomes, mc=0)
    assert text.count("<tr class=") == 2
    assert "yz_motion_ratio_80mm</td><td>proto_80mm" in text and "<td>trained</td>" in text
    assert "<td>predicted</td>" in text and "1 of 1 predicted checks hold" in text
    index = tmp_path / "index.html"
    index.write_text(text)
    assert _rendered(index, tmp_path) == "loaded 0"


def test_a_bad_out_or_duration_fails_before_any_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["figures", "--out", str(blocker / "sub")]) == 2
    assert main(["figures", "--out", str(tmp_path / "ok"), "--duration", "0.2"]) == 2
    assert "--duration must be over the 0.5 s transient" in capsys.readouterr().err
