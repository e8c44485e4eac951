"""The report as a scientist publishes it: vector figures beside 300-dpi PNGs, bands within what a metric can
take, legends that cover no data, gaps in the error lines explained, one self-contained report.html (checked in
headless Chromium), and ``af report DIR`` rebuilding all of it from results.json and the bags.

The experiment directory here is a miniature built without the graph: synthetic evaluations (AF right everywhere
with a wide spread, EF right only at 0 degrees, so that its error lines have gaps) and bags with the world states
and trial events the report reads.
"""

from __future__ import annotations

import html
import html.parser
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from af_core import topics
from af_experiment.experiment import PROFILES, Experiment, with_overrides
from af_experiment.figures import trajectories_figure
from af_experiment.report import collect_runs, embed_images, epoch_list, rmse_gaps, write_report
from af_predictor.plots import PNG_DPI, results_figure, save_figure

AF = str(Path(sys.prefix) / "bin" / "af")
AXIS = list(topics.REPORT_AXIS_DEG)
ACTIONS, OBJECTS = ("push", "bring_left"), ("sphere", "vertical_cylinder")


def synthetic_run(frame: str, source: str = "sim") -> dict:
    """An evaluation in ``af eval``'s structure: AF right everywhere (std 0.3: a band above 1 unclipped), EF
    right at 0 degrees only (no error beyond: gaps), no window at +-90 degrees."""

    def cells(value):
        return {o: {a: value(o, a) for a in ACTIONS} for o in OBJECTS}

    def accuracy(viewpoint: int) -> float | None:
        if abs(viewpoint) == 90:
            return None
        return 1.0 if frame == "af" or viewpoint == 0 else 0.0

    acc = [accuracy(v) for v in AXIS]
    error = [None if a in (None, 0.0) else 2.0 + abs(v) / 60 for a, v in zip(acc, AXIS, strict=True)]
    std = [None if e is None else 0.3 for e in error]
    return {
        "study": "multi", "setting": "fixed", "source": source, "frame": frame, "seeds": [7, 13],
        "objects": list(OBJECTS), "actions": list(ACTIONS), "viewpoints_deg": AXIS,
        "n_samples": cells(lambda o, a: [0 if x is None else 2 for x in acc]),
        "accuracy": cells(lambda o, a: {"mean": acc, "std": [None if x is None else 0.3 for x in acc]}),
        "angle_rmse_deg": cells(lambda o, a: {"mean": error, "std": std}),
        "effect_rmse_cm": cells(lambda o, a: {"mean": error, "std": std}),
        "rmse_epochs": {"epochs": [1, 2], "windows": 2, "angle_rmse_deg": [[9.0, 8.0], [4.0, 3.0]],
                        "effect_rmse_cm": [[5.0, 6.0], [2.0, 2.5]]},
    }  # fmt: skip


def write_bag(path: Path, first_trial_id: int, actions: tuple[str, ...], obj: str) -> None:
    """World states (a straight reach per trial) and trial events: what the report's trajectories read."""
    from rclpy.serialization import serialize_message

    from af_bag.writer import BagWriter
    from af_msgs.msg import TrialEvent, WorldState

    with BagWriter(path) as bag:
        bag.add_topic(topics.WORLD_STATE, "af_msgs/msg/WorldState")
        bag.add_topic(topics.TRIAL_EVENTS, "af_msgs/msg/TrialEvent")
        t = 0
        for trial_id, action in enumerate(actions, start=first_trial_id):
            start = np.array([0.2, 0.1 * (trial_id % 3), 1.2])
            for tick, s in enumerate(np.linspace(0.0, 1.0, 21), start=1):
                state = WorldState(tick=tick, trial_id=trial_id, object_type=obj)
                p = state.gripper_pose.position
                p.x, p.y, p.z = start + s * (np.array([0.47, 0.0, 1.1]) - start)
                t += 1
                bag.write(topics.WORLD_STATE, serialize_message(state), t)
            end = TrialEvent(event=TrialEvent.END, trial_id=trial_id, study="multi", setting="fixed")
            end.action, end.object_type = action, obj
            p = end.object_initial_pose.position
            p.x, p.y, p.z = 0.47, 0.0, 1.08
            t += 1
            bag.write(topics.TRIAL_EVENTS, serialize_message(end), t)


def miniature(out: Path) -> Experiment:
    """An experiment directory as ``af experiment`` leaves it before its report, for the simulator source."""
    profile = with_overrides(
        PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7, 13), epochs=1, observers=(0, 180),
        actions=ACTIONS, objects=OBJECTS,
    )  # fmt: skip
    experiment = Experiment(profile, out, ("sim",))
    experiment.check_profile()
    for stage in experiment.plan.graphs:
        write_bag(experiment.bag(stage.name), stage.first_trial_id, ACTIONS, OBJECTS[0])
    for stage in experiment.plan.models:
        experiment.evaluation(stage).mkdir(parents=True)
        run = synthetic_run(stage.frame, stage.source)
        (experiment.evaluation(stage) / "results.json").write_text(json.dumps(run))
    return experiment


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory) -> Path:
    experiment = miniature(tmp_path_factory.mktemp("experiment") / "exp")
    write_report(experiment, collect_runs(experiment), 1.5)
    return experiment.out


def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def test_the_legends_lie_outside_every_axes_where_they_cover_no_data():
    for fig in (
        results_figure(synthetic_run("ef")),
        trajectories_figure([{"action": a, "object": "sphere", "hand": [[0.2, 0.0, 1.2], [0.47, 0.0, 1.1]],
                              "object_initial": [0.47, 0.0, 1.08]} for a in ACTIONS]),
    ):  # fmt: skip
        renderer = _drawn(fig)
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), (ax.get_title(), box, ax.bbox)
        assert box.y0 >= 0 and box.x0 >= 0 and box.x1 <= fig.bbox.x1, "the legend is cut off"


def test_bands_stay_within_what_the_metric_can_take_and_gaps_are_marked():
    fig = results_figure(synthetic_run("af"))
    accuracy_axes, error_axes = fig.axes[: len(OBJECTS)], fig.axes[len(OBJECTS) :]
    for ax in fig.axes:
        for band in ax.collections:
            y = np.concatenate([path.vertices[:, 1] for path in band.get_paths()])
            assert y.min() >= 0.0
            if ax in accuracy_axes:
                assert y.max() <= 1.0, "the accuracy band runs above 1"
    ef = results_figure(synthetic_run("ef"))
    markers = [line for ax in ef.axes[len(OBJECTS) :] for line in ax.get_lines() if line.get_marker() == "x"]
    gap_deg = sorted({v for v in AXIS if v != 0 and abs(v) != 90})
    assert markers and sorted(set(np.concatenate([m.get_xdata() for m in markers]))) == gap_deg
    assert any("no correct recognition" in t.get_text() for t in ef.legends[0].get_texts())
    assert not [line for ax in error_axes for line in ax.get_lines() if line.get_marker() == "x"]


def test_figures_are_written_as_png_at_300_dpi_svg_and_pdf(tmp_path):
    from PIL import Image

    png = save_figure(results_figure(synthetic_run("af")), tmp_path / "figure.png")
    assert png == tmp_path / "figure.png"
    with Image.open(png) as image:
        assert round(image.info["dpi"][0]) == PNG_DPI and image.width >= 8 * PNG_DPI
    assert (tmp_path / "figure.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "figure.pdf").read_bytes().startswith(b"%PDF")


def test_the_report_explains_the_gaps_and_embeds_every_figure(report_dir):
    text = (report_dir / "report.md").read_text()
    assert "Gaps in the angle and effect RMSE lines of EF with sim data" in text
    assert "Gaps in the angle and effect RMSE lines of AF" not in text
    assert "sphere push at -150, -120, -60, -30, 30, 60, 120, 150, 180 deg" in text
    for name in ("multi-fixed-sim-af", "multi-fixed-sim-ef", "multi-fixed-trajectories", "rmse_epochs"):
        for suffix in ("png", "svg", "pdf"):
            assert (report_dir / "figures" / f"{name}.{suffix}").stat().st_size > 5_000, (name, suffix)
        assert f"figures/{name}.png" in text
    assert "| multi-fixed | ef | sim | 2 | 2 | 3.50 ± 0.50 | 2.25 ± 0.25 |" in text  # after the last epoch
    assert "after epochs 1, 2 (over every" in text and epoch_list([100, 200, 300, 400]) == "100, 200, ..., 400"
    page = (report_dir / "report.html").read_text()
    assert page.count("<img") == 4 == page.count('src="data:image/svg+xml;base64,')
    assert 'src="figures/' not in page  # nothing the page needs beside it
    assert rmse_gaps(synthetic_run("af")) == []


def test_embedding_leaves_other_sources_alone(tmp_path):
    (tmp_path / "a.png").write_bytes(b"\x89PNG")
    html = '<img alt="x" src="a.png" /><img src="missing.png"><img src="data:image/png;base64,AA==">'
    out = embed_images(html, tmp_path)
    assert out.count("data:image/png;base64,") == 2 and 'src="missing.png"' in out


def test_af_report_rebuilds_the_same_report_from_results_json_and_the_bags(report_dir, tmp_path):
    copy = tmp_path / "exp"
    shutil.copytree(report_dir, copy)
    before = {p.name: p.read_bytes() for p in (copy / "figures").iterdir()}
    report = (copy / "report.md").read_text()
    shutil.rmtree(copy / "eval")  # nothing is evaluated again: results.json holds the runs
    shutil.rmtree(copy / "figures")
    (copy / "report.md").unlink()
    result = subprocess.run([AF, "report", str(copy)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "| multi-fixed | AF | sim |" in result.stdout and "report.html" in result.stdout
    assert (copy / "report.md").read_text() == report
    assert {p.name: p.read_bytes() for p in (copy / "figures").iterdir()} == before, "figures differ on a rebuild"


def test_af_report_names_a_missing_bag_and_leaves_its_sections_out(report_dir, tmp_path, capsys):
    from af_core import cli

    copy = tmp_path / "exp"
    shutil.copytree(report_dir, copy, ignore=shutil.ignore_patterns("figures"))
    shutil.rmtree(copy / "bags" / "multi-fixed-test-000")
    assert cli.main(["report", str(copy)]) == 0
    assert f"no bag {copy / 'bags' / 'multi-fixed-test-000'}" in capsys.readouterr().err
    text = (copy / "report.md").read_text()
    assert "figures/multi-fixed-sim-ef.png" in text and "trajectories" not in text


def test_af_report_names_a_directory_without_results(tmp_path, capsys):
    from af_core import cli

    for directory in (tmp_path, tmp_path / "nowhere"):
        assert cli.main(["report", str(directory)]) == 2
        assert f"af report: error: {directory} has no results.json" in capsys.readouterr().err
    (tmp_path / "results.json").write_text('{"runs": []}')
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "is not the results file of an 'af experiment' run" in capsys.readouterr().err
    assert cli.main(["report", "--help"]) == 0
    assert "af report out/quick" in capsys.readouterr().out


# --- the page in a browser ----------------------------------------------------------------------------------

CHECK = """<script>
window.addEventListener("load", () => {
  const images = [...document.images].map((img) => [img.complete, img.naturalWidth, img.naturalHeight]);
  const anchors = [...document.querySelectorAll("a[href^='#']")].filter(
    (a) => !document.getElementById(decodeURIComponent(a.getAttribute("href").slice(1))));
  const out = document.createElement("pre");
  out.id = "af-check";
  out.textContent = JSON.stringify({images, brokenAnchors: anchors.length, title: document.title});
  document.body.appendChild(out);
});
</script>"""


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        values = dict(attrs)
        for key in ("href", "src"):
            if values.get(key) and not values[key].startswith(("data:", "#")):
                self.links.append(values[key])


def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if not found:
        pytest.skip("no chromium: tools/test.sh installs Debian's 'chromium' where it runs as root with apt-get")
    return found


# Offline and on this machine only: no name resolves, no proxy, no background traffic.
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--host-resolver-rules=MAP * ~NOTFOUND", "--no-proxy-server",
    "--allow-file-access-from-files", "--virtual-time-budget=10000",
]  # fmt: skip


def test_report_html_shows_every_figure_in_headless_chromium(report_dir, tmp_path):
    browser = chromium()
    page = (report_dir / "report.html").read_text()
    parser = _Links()
    parser.feed(page)
    broken = [link for link in parser.links if "://" in link or not (report_dir / link).exists()]
    assert not broken, f"the page needs files or addresses beside it: {broken}"
    # The page alone, in a directory of its own: nothing beside it to load.
    alone = tmp_path / "alone" / "report.html"
    alone.parent.mkdir()
    alone.write_text(page.replace("</body>", CHECK + "</body>"))
    profile = tmp_path / "profile"
    argv = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--dump-dom", alone.as_uri()]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    start = result.stdout.index('<pre id="af-check">') + len('<pre id="af-check">')
    check = json.loads(html.unescape(result.stdout[start : result.stdout.index("</pre>", start)]))
    assert check["title"].startswith("AF mirror experiment") and check["brokenAnchors"] == 0
    assert len(check["images"]) == 4
    for complete, width, height in check["images"]:
        assert complete and width > 0 and height > 0, check["images"]
    shot = tmp_path / "page.png"
    argv = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1280,2400", f"--screenshot={shot}"]
    subprocess.run([*argv, alone.as_uri()], capture_output=True, timeout=120, check=True)
    assert shot.stat().st_size > 20_000


def test_af_report_on_a_full_disk_names_the_file_and_keeps_what_was_there(report_dir, small_disk):
    """A report rebuilt where the disk fills up: exit 1 with one line naming the file, no traceback; the old
    results.json and report.md stay whole and no temporary file is left."""
    copy = small_disk / "exp"
    shutil.copytree(report_dir, copy)
    before = {name: (copy / name).read_bytes() for name in ("results.json", "report.md")}
    small_disk.fill(leave=8 * 1024)  # less than any figure
    result = subprocess.run([AF, "report", str(copy)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0] and str(copy) in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert {name: (copy / name).read_bytes() for name in before} == before
    assert not [p for p in copy.rglob("*.tmp")]
