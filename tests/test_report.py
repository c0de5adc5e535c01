"""The reproduction report as a document: report.md shows every figure it writes where it is
discussed, report.html is the same report in one file that needs nothing else, the paper's
numbers stand beside ours; the planner times are medians; the figures label their cable curves
and compare the controller's position with the platform's like with like. Built from synthetic
metrics and runs (the reproduction itself: tests/test_plugin_elements.py)."""

from __future__ import annotations

import base64
import html
import re
import struct
import zlib
from collections import Counter
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pytest

import analysis.study.figures as figures
import analysis.study.reproduce as rep
from analysis.study import timing
from analysis.study.metrics import estimation_error, loop_metrics, tracking_error
from analysis.study.report_document import (
    BulletList,
    Document,
    Figure,
    Heading,
    Paragraph,
    Table,
    from_markdown,
)
from cosim.control.element import load_element
from cosim.loop.assembly import LoopRun
from cosim.loop.options import LoopOptions
from cosim.robot.trajectory import PLANNERS

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png(path: Path, shade: int) -> bytes:
    """A 1 x 1 grey PNG (written by hand: its bytes differ with ``shade``)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    data = (PNG_SIGNATURE + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes([0, shade % 256]))) + chunk(b"IEND", b""))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def _metrics(k: int) -> dict:
    """Metrics of a run, different for each ``k`` (the keys the report reads)."""
    return {"turning_point_errors_m": [0.01 * (k + 1), 0.02 * (k + 1)],
            "mean_error_m": 0.001 * (k + 1), "max_error_m": 0.003 * (k + 1),
            "final_error_m": 0.0005, "tension_min_N": 40.0 + k, "tension_max_N": 900.0,
            "torque_max_abs_Nm": 5.0, "max_tension_step_N": 1.5, "slack_fraction": 0.0,
            "saturation_fraction": 0.0, "completed": True, "torque_disturbance_Nm": 1.0,
            "gust_N": 60.0, "noise_rad_s": 0.02}


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Path, dict, Document]:
    """The report of the full matrix from synthetic metrics and figures, written to disk."""
    out = tmp_path_factory.mktemp("report")
    matrix = rep.experiment_matrix()
    metrics = {name: _metrics(k) for k, name in enumerate(matrix)}
    jobs = [j for j in rep._figure_jobs(rep.DENSITIES, PLANNERS, rep.EXTRA_CONTROLLERS, out)
            if set(j.needs) <= set(matrix)]
    drawn = [(job, out / "fig6_9_quintic_dob_torque" / name if len(job.captions) > 1
              else out / name) for job in jobs for name in job.captions]
    for k, (_, path) in enumerate(drawn):
        _png(path, k)
    study = rep.robustness_matrix()
    rows = rep._robustness_rows(study, {name: _metrics(0) for name in study})
    times = {p: 1e-3 * (k + 1) for k, p in enumerate(PLANNERS)}
    names = [load_element(spec).__qualname__ for spec in rep.EXTRA_CONTROLLERS]
    doc = rep._report(metrics, rep.DENSITIES, PLANNERS, times, drawn, out, names, rows)
    doc.write(out)
    return out, metrics, doc


class _Page(HTMLParser):
    """Every tag with its attributes, and the text inside each tag name."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.open: list[str] = []
        self.text: dict[str, list[str]] = {}

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag != "img":
            self.open.append(tag)

    def handle_endtag(self, tag):
        if self.open and self.open[-1] == tag:
            self.open.pop()

    def handle_data(self, data):
        for tag in set(self.open):
            self.text.setdefault(tag, []).append(data)


def test_report_md_shows_every_figure_it_writes_once_with_a_caption(written):
    out, _, doc = written
    md = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    pngs = {p.relative_to(out).as_posix() for p in out.rglob("*.png")}
    assert len(pngs) == len(doc.figures) == 2 * 4 + 4  # per density 4; Figs. 6/9's run: 4
    assert Counter(unquote(link) for link in links) == Counter(pngs)  # each exactly once
    assert all((out / unquote(link)).is_file() for link in links)  # relative, resolving
    for n, link in enumerate(links, start=1):  # the caption right below its image
        assert f"![Figure {n}]({link})\n\n*Figure {n}. " in md
    # shown where they are discussed: Fig. 5 under transition planning, Fig. 8 under the
    # observer, the controllers' figure under the controllers
    sections = re.split(r"^## ", md, flags=re.M)
    where = {s.splitlines()[0]: s for s in sections}
    assert "fig5_planners_rho=0.0456.png" in where["Transition planning"]
    assert "fig8_dob_rho=0.456.png" in where["The disturbance observer"]
    assert "controllers_HeavyCableController_rho=0.0456.png" in where[
        "The controllers side by side"]
    assert "Figures: " not in md  # no longer a list of file names


def test_report_html_opens_without_the_folders_other_files(written):
    out, _, doc = written
    page = _Page()
    page.feed((out / "report.html").read_text())
    images = [a for tag, a in page.tags if tag == "img"]
    assert len(images) == len(doc.figures)
    pngs = Counter(p.read_bytes() for p in out.rglob("*.png"))
    inlined = Counter()
    for image in images:
        head, _, data = image["src"].partition(",")
        assert head == "data:image/png;base64"
        inlined[base64.b64decode(data, validate=True)] += 1
    assert inlined == pngs  # every figure of report.md, and nothing else
    # nothing fetched or linked: no src or href but the data URIs, no style sheets or scripts
    refs = [(tag, k, v) for tag, a in page.tags for k, v in a.items() if k in ("src", "href")]
    assert all(v.startswith("data:image/png;base64,") for _, _, v in refs)
    assert not {"link", "script", "iframe"} & {tag for tag, _ in page.tags}
    # the blocks render: headings, tables with captions, lists, inline code, figure captions
    tags = Counter(tag for tag, _ in page.tags)
    md = (out / "report.md").read_text()
    assert tags["table"] == md.count("\n|---") and tags["caption"] == 4
    assert tags["h1"] == 1 and tags["h2"] == md.count("\n## ") and tags["li"] >= 5
    assert tags["figcaption"] == len(doc.figures) and tags["code"] >= 3
    assert "cablecam dob-design" in page.text["code"]
    assert "**" not in "".join(page.text["body"])  # the bold marks rendered, not shown


def test_the_paper_beside_ours_and_the_controllers_side_by_side(written):
    out, metrics, doc = written
    tables = [b for b in doc.blocks if isinstance(b, Table)]
    paper = tables[0]
    assert paper.header == ("quantity", "paper", "ours, 0.0456 kg/m", "ours, 0.456 kg/m")
    rows = {r[0]: r[1:] for r in paper.rows}
    none = metrics["none nodob rho=0.0456"]["turning_point_errors_m"]
    quintic = metrics["quintic nodob rho=0.0456"]["turning_point_errors_m"]
    cut = rows["quintic planning cuts them, p2 / p3"]
    assert cut[0] == "8.8x / 7.0x"  # 0.1138 / 0.0129, 0.1111 / 0.0159
    assert cut[1] == f"{none[0] / quintic[0]:.1f}x / {none[1] / quintic[1]:.1f}x"
    assert rows["mean error, quintic, PD feed-forward + observer (m)"][:2] == (
        "0.04", f"{metrics['quintic dob rho=0.0456']['mean_error_m']:.4f}")
    assert rows["planning time, parabolic / cubic / quintic (any density)"] == (
        "0.33 s / 0.48 s / 0.68 s", "2.00 / 3.00 / 4.00 ms", "as left")
    sides = next(t for t in tables if t.header[1:] == (
        "paper's PD feed-forward", "paper's PD feed-forward + observer",
        "HeavyCableController", "HeavyCableController + observer"))
    friction = {r[0]: r[1:] for r in sides.rows}["0.456 kg/m: mean error, drive friction (m)"]
    heavy = [metrics[f"HeavyCableController quintic{o} friction rho=0.456"]["mean_error_m"]
             for o in ("", " dob")]
    assert friction == ("–", "–", *(f"{x:.4f}" for x in heavy))  # none for the paper's
    md = (out / "report.md").read_text()
    a, b = (metrics[f"quintic {o} rho=0.456"]["mean_error_m"] for o in ("nodob", "dob"))
    assert f"with it {b:.4f} m (paper 0.16 vs 0.04 m): ratio {a / b:.2f}" in md  # beside Fig. 8
    # "Why ours differ" quotes what this run's friction rows measured, not a number kept in text
    heavy_clean = [metrics[f"HeavyCableController quintic{o} rho=0.0456"]["mean_error_m"]
                   for o in ("", " dob")]
    light = [metrics[f"HeavyCableController quintic{o} friction rho=0.0456"]["mean_error_m"]
             for o in ("", " dob")]
    assert (f"0.0456 kg/m: {light[0] / light[1]:.1f}x with drive friction, "
            f"{heavy_clean[0] / heavy_clean[1]:.2f} on the clean plant") in md
    assert f"0.456 kg/m: {heavy[0] / heavy[1]:.1f}x with drive friction" in md
    # and the sag from the plant's statics (docs/modelling.md: 5.7 and 7.3 m at p1, 10 nodes)
    sag = re.search(r"sag by metres \((\S+) and (\S+) m at p1 on cables 2 and 3, the plant's "
                    r"statics\)", md)
    assert sag and 5.0 < float(sag[1]) < float(sag[2]) < 8.0, sag
    assert r"max \|tau\| (N m)" in md  # a pipe in a cell escaped
    assert "## Robustness of the default controller" in md
    assert "**Verdict: 11 of 11 runs" in md or "**Verdict: 0 of 11 runs" in md


def test_markdown_of_the_subset_reads_back_as_the_same_blocks(tmp_path):
    blocks = [Heading("Title", 1), Paragraph("A `code` span and **bold** text, |X - X_d|."),
              BulletList(("one", "two `x`")),
              Table(("a", "b|c"), (("1", "**2**"), ("", "x")))]
    text = Document(list(blocks)).to_markdown()
    assert from_markdown(text) == blocks
    with pytest.raises(ValueError, match="table row 0 has 1 cells, the header 2"):
        Table(("a", "b"), (("1",),))
    with pytest.raises(ValueError, match=r"needs a \|---\| rule"):
        from_markdown("| a | b |\n| 1 | 2 |")
    with pytest.raises(FileNotFoundError, match="figure 1 of the report"):
        Document([Figure(Path("missing.png"), "gone")]).to_html(tmp_path)


def test_planner_times_are_medians_of_repeated_calls(monkeypatch):
    """A fake clock and planner: each planner's calls take the times scripted for it; the
    untimed warm-up calls take a long cold second."""
    now = [0.0]
    scripted = {p: [1.0, 1.0, *(1e-3 * np.array([5, 1, 9, 2, 3]) * (k + 1))]
                for k, p in enumerate(PLANNERS)}
    calls = {p: iter(d) for p, d in scripted.items()}

    class Planned:
        def __init__(self, method):
            self.method = method

        def sample(self, t):
            now[0] += next(calls[self.method])

    monkeypatch.setattr(rep, "plan", lambda waypoints, durations, method: Planned(method))
    monkeypatch.setattr(timing, "perf_counter", lambda: now[0])
    times = rep.planner_times(repeat=5, warmup=2)
    # the middle of 1, 2, 3, 5, 9 ms, times each planner's factor; not the cold 1 s
    assert times == pytest.approx({p: 3e-3 * (k + 1) for k, p in enumerate(PLANNERS)})
    assert all(next(calls[p], None) is None for p in PLANNERS)  # 2 + 5 calls each
    walls, _ = timing.call_times(lambda: now.__setitem__(0, now[0] + 0.25), 3)
    assert walls == [0.25, 0.25, 0.25]
    with pytest.raises(ValueError, match="repeat must be at least 1 call, got 0"):
        timing.call_times(lambda: None, 0)


def _synthetic_run(speed: float = 3.75, h: float = 1e-3, offset: float = 0.002) -> LoopRun:
    """A run on a straight line at ``speed`` (m/s) whose platform trails the reference by
    ``offset`` (m) along the motion, and whose controller knows the platform's position one
    step ``h`` late, as the tracker gives it."""
    t = np.arange(0.0, 0.5 + h / 2, h)
    n = len(t)
    columns = {"time": t}
    Xd = np.stack([10.0 + speed * t, np.full(n, 10.0), np.full(n, 5.0)], axis=1)
    X = Xd - [offset, 0.0, 0.0]
    X_est = np.concatenate([X[:1], X[:-1]])
    for k in range(3):
        columns[f"plant.platform.r[{k + 1}]"] = X[:, k]
        columns[f"traj.X_d[{k + 1}]"] = Xd[:, k]
        columns[f"ctrl.X_est[{k + 1}]"] = X_est[:, k]
        for name in ("plant.platform.v", "traj.V_d"):
            columns[f"{name}[{k + 1}]"] = np.full(n, speed if k == 0 else 0.0)
        for name in ("plant.platform.a", "traj.A_d"):
            columns[f"{name}[{k + 1}]"] = np.zeros(n)
    for i in range(1, 5):
        for name in ("cable[{}].T_pulley", "cable[{}].T_low", "cable[{}].L0"):
            columns["plant." + name.format(i)] = np.full(n, 100.0 * i)
        for name in ("obs.d_hat[{}]", "obs.tau2[{}]", "obs.tau[{}]"):
            columns[name.format(i)] = np.full(n, 0.1 * i)
    for name in ("plant.cable[{}].slack", "plant.motor[{}].saturated"):
        for i in range(1, 5):
            columns[name.format(i)] = np.zeros(n)
    result = np.zeros(n, dtype=[(k, float) for k in columns])
    for k, v in columns.items():
        result[k] = v
    return LoopRun(LoopOptions(step=h, durations=(0.5,), waypoints=((10, 10, 5), (12, 10, 5)),
                               **rep.PAPER_LOOP), result, wall_time_s=0.0)


def test_the_controllers_error_is_compared_like_with_like():
    """The platform trails the reference by 2 mm; the controller's position, one step old,
    against the reference of now would add h |V| = 3.75 mm that nobody makes."""
    run = _synthetic_run()
    r = run.result
    np.testing.assert_allclose(tracking_error(r), 0.002)
    np.testing.assert_allclose(tracking_error(r, believed=True), 0.002)  # what it acted on
    np.testing.assert_allclose(estimation_error(r), 0.0, atol=1e-12)
    X_est = np.stack([r[f"ctrl.X_est[{k}]"] for k in (1, 2, 3)], axis=1)
    Xd = np.stack([r[f"traj.X_d[{k}]"] for k in (1, 2, 3)], axis=1)
    stale = np.linalg.norm(X_est - Xd, axis=1)[1:]  # the old "believed" error
    np.testing.assert_allclose(stale, 0.002 + 3.75e-3)
    m = loop_metrics(run)
    assert m["mean_error_estimate_m"] == pytest.approx(0.002)
    assert m["max_estimation_error_m"] == pytest.approx(0.0, abs=1e-12)


def test_every_four_curve_plot_labels_its_cables(monkeypatch, tmp_path):
    drawn = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.setdefault(path.name, fig)
                        and path)
    run = _synthetic_run()
    figures.run_figures(run, tmp_path)
    figures.compare_planners([run, run], tmp_path / "planners.png")
    figures.compare_tracking([run, run], ["a", "b"], tmp_path / "compare.png")
    assert set(drawn) == {*figures.RUN_FIGURES, "planners.png", "compare.png"}

    def legends(fig) -> list[list[str]]:
        found = [*fig.legends, *(ax.get_legend() for ax in fig.axes)]
        return [[t.get_text() for t in lg.get_texts()] for lg in found if lg is not None]

    for name, fig in drawn.items():
        four = [ax for ax in fig.axes if len(ax.get_lines()) == 4]  # a curve per cable
        if four:
            assert list(figures.CABLES) in legends(fig), name
    tracking = legends(drawn["tracking.png"])[-1]
    assert tracking == ["true |X(t) - X_d(t)|", "controller's view |X_est(t) - X_d(t - h)|",
                        "estimation error |X_est(t) - X(t - h)|"]
    assert ["x", "y", "z", "reference"] in legends(drawn["motion.png"])


def test_on_a_short_run_the_controller_knows_where_the_platform_is():
    """The default controller, the tracker's measurement: its position is the platform's one
    step earlier, exactly; against the reference of now it would be millimetres off."""
    from cosim.loop.assembly import run_closed_loop

    run = run_closed_loop(LoopOptions(nodes=4, cable_density=0.0456, durations=(1.5,),
                                      waypoints=((10, 10, 5), (11.5, 11, 5.5))))
    m = loop_metrics(run)
    assert m["completed"] and m["max_estimation_error_m"] < 1e-9
    r = run.result
    X_est = np.stack([r[f"ctrl.X_est[{k}]"] for k in (1, 2, 3)], axis=1)
    Xd = np.stack([r[f"traj.X_d[{k}]"] for k in (1, 2, 3)], axis=1)
    speed = max(np.linalg.norm([r[f"traj.V_d[{k}]"] for k in (1, 2, 3)], axis=0))
    # the old figure's phantom: up to h |V| (2.3 mm here) off the true error
    phantom = np.abs(np.linalg.norm(X_est - Xd, axis=1) - tracking_error(r)).max()
    assert phantom > 1e-3 and phantom == pytest.approx(speed * run.options.step, rel=0.1)
    assert m["mean_error_estimate_m"] == pytest.approx(m["mean_error_m"], rel=0.05)


@pytest.mark.parametrize("text", [
    "gain <kp> for motor[*].A and cable[*].c & x_y R&D &amp; _a_ b_",
    "p1 -> p2, psi >= 0.63 s", "> not a quote", "# not a heading", "- not a list",
    "|X - X_d| a*b*c [x](y) back\\slash",
    "`motor[*].A` in code, **bold_x** in bold"])
def test_markdown_shows_the_text_the_html_shows(text, tmp_path):
    """A CommonMark renderer (markdown-it, not ours) reads report.md as the same text as
    report.html shows: nothing outside code and bold turns into markup, and the reader of the
    subset gets the text back."""
    from markdown_it import MarkdownIt

    doc = Document([Paragraph(text), Table(("quantity", text), (("a", text),), text)])
    rendered = MarkdownIt("commonmark").enable("table").render(doc.to_markdown())
    page = doc.to_html(tmp_path)

    def shown(markup: str) -> list[str]:
        markup = re.sub(r"</?code>", "`", markup)
        markup = re.sub(r"</?strong>", "**", markup)
        return [html.unescape(re.sub(r"<[^>]+>", "", cell))
                for cell in re.findall(r"<(?:p|td|th)>(.*?)</(?:p|td|th)>", markup, re.S)]

    assert shown(rendered)[:4] == [text, "quantity", text, "a"]
    assert shown(page)[:4] == [text, "quantity", text, "a"]
    assert from_markdown(doc.to_markdown())[0] == Paragraph(text)
