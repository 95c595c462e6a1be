"""Stability reports: data.json against its schema and independent references, figures, Markdown and HTML.

The report under test is built for ``linear-scalar`` (x' = x + 0.5 u(t - 1), alpha = -4 x, gain 2), whose
numbers are known exactly: the stage error obeys e' = e - 2 e(t - 1/m), whose rightmost root is
``1 + W_0(-2 H e^{-H}) / H`` (Lambert W, H = 1/m), and by Hayes' theorem it is stable iff
H < arccos(1/2) / sqrt(3) = 0.6046, i.e. m >= 2: the empirical minimum m is 2.
The committed reports in ``reports/`` are checked against the paper's printed numbers.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import os
import pathlib
import re
import shutil
import struct
import subprocess
import zlib

import numpy as np
import pytest
from scipy.special import lambertw

from seqpred_verify._progress import log_lines
from seqpred_verify.report import Report, build_report, canonical_json, collect, load_schema, render_markdown, validate
from seqpred_verify.report.build import Progress, schema_errors

REPO = pathlib.Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"


def lambert_rate(H: float) -> float:
    """Exact decay rate of e' = e - 2 e(t - H): minus the real part of the principal root."""
    return float(-(1.0 + lambertw(-2.0 * H * np.exp(-H), 0) / H).real)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("report")
    report, paths = build_report("linear-scalar", out, T=40.0, n_random=3)
    return report, paths


def png_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, pos = [], 8
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        assert zlib.crc32(kind + body) == struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])[0]
        chunks.append((kind, body))
        pos += 12 + length
    return chunks


# ------------------------------------------------------------------------------------------ schema


def test_data_json_validates_against_schema(built):
    report, paths = built
    data = json.loads(pathlib.Path(paths["data"]).read_text())
    assert data["schema_version"] == "1.2.0"
    assert data["simulation"]["engine"] == "lure"  # linear-scalar is a Lur'e design: the Lur'e kernel, fixed
    assert "(lure engine)" in data["simulation"]["message"]
    assert data["example"]["signals"] == {
        "states": [{"name": "x", "unit": ""}],
        "inputs": [{"name": "u", "unit": ""}],
        "outputs": [{"name": "y", "unit": ""}],
    }
    assert data["example"]["from_paper"] is False and data["example"]["source"] == "linear-scalar"
    assert validate(data) == []
    schema = load_schema()
    assert schema_errors(data, schema) == []  # the built-in validator, whether or not jsonschema is installed


def test_jsonschema_package_agrees_when_installed(built):
    jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is not installed; the built-in validator ran")
    data = json.loads(pathlib.Path(built[1]["data"]).read_text())
    jsonschema.Draft202012Validator.check_schema(load_schema())
    jsonschema.validate(data, load_schema())


def test_validator_rejects_broken_documents(built):
    data = json.loads(pathlib.Path(built[1]["data"]).read_text())
    schema = load_schema()
    cases = []
    missing = copy.deepcopy(data)
    del missing["stages"]
    cases.append((missing, "missing required key 'stages'"))
    wrong_version = copy.deepcopy(data)
    wrong_version["schema_version"] = "0.9"
    cases.append((wrong_version, "schema_version"))
    bad_verdict = copy.deepcopy(data)
    bad_verdict["checks"][0]["verdict"] = "ok"
    cases.append((bad_verdict, "checks[0].verdict"))
    bad_type = copy.deepcopy(data)
    bad_type["stages"][0]["rate"] = "fast"
    cases.append((bad_type, "stages[0].rate"))
    extra = copy.deepcopy(data)
    extra["timestamp"] = "2026-01-01"
    cases.append((extra, "unexpected key 'timestamp'"))
    for doc, fragment in cases:
        errors = schema_errors(doc, schema)
        assert any(fragment in e for e in errors), (fragment, errors)


# ------------------------------------------------------------------------------------------ numbers


def test_stage_rates_match_lambert_w(built):
    report, _ = built
    exact = lambert_rate(1.0 / 5)  # design m = 5, d = 1
    assert exact == pytest.approx(1.9596946959, rel=1e-9)
    stage1 = report.data["stages"][0]
    assert stage1["index"] == 1 and stage1["kind"] == "exponential"
    assert stage1["exact_homogeneous_rate"] == pytest.approx(exact, rel=1e-8)
    assert stage1["rate"] == pytest.approx(exact, rel=1e-3)  # fitted envelope of the simulated e_1
    assert [s["index"] for s in report.data["stages"]] == [1, 2, 3, 4, 5]
    plant = next(c for c in report.data["checks"] if c["id"] == "linearisation.plant")
    assert plant["evidence"]["rate"] == pytest.approx(1.0, rel=1e-8)  # x' = x + 0.5 (-4 x) = -x


def test_empirical_minimum_m_is_hayes_bound(built):
    report, _ = built
    emp = report.data["bounds"]["empirical"]
    assert emp["m_min"] == 2  # Hayes: H = 1/m < 0.6046
    assert [t["m"] for t in emp["tried"]] == [1, 2]
    m1 = emp["tried"][0]
    assert not m1["converged"]
    assert m1["worst_plant_rate"] == pytest.approx(lambert_rate(1.0), rel=0.02)  # the unstable mode, -0.4694


def test_bounds_table_matches_formulas(built):
    report, _ = built
    stated, corrected = report.data["bounds"]["design"]
    assert (stated["kind"], corrected["kind"]) == ("stated", "corrected")
    assert stated["value"] == pytest.approx((1.0 + 1.0) ** 2 * 1.0)  # (m): (L_f + 1)^2 d
    assert corrected["value"] == pytest.approx(2.0 * (1.0 + 2.0) * 1.0 / 1.0)  # k (L_f + k) d / eps
    assert stated["met"] and not corrected["met"]


def test_property_runs_and_verdicts(built):
    report, _ = built
    pr = report.data["property_runs"]
    assert pr["count"] == 3 and pr["passed"] == 3 and pr["failed"] == 0 and pr["failures"] == []
    assert 0.5 < pr["worst_plant_rate"] <= 1.0 + 1e-6  # no history decays faster than the delay-free loop x' = -x
    assert report.data["simulation"]["status"] == "converged"
    verdicts = report.data["verdicts"]
    assert sum(verdicts.values()) == len(report.data["checks"])
    lip = {r["id"]: r for r in report.data["lipschitz"]}
    assert lip["lipschitz.f"]["upper"] == pytest.approx(1.0, rel=1e-8)  # max(|A|, |B|) = max(1, 0.5)


def test_floats_rounded_keys_sorted_no_timestamps(built):
    text = pathlib.Path(built[1]["data"]).read_text()
    data = json.loads(text)
    assert text == canonical_json(data)  # sorted keys, rounded: the canonical form is a fixed point

    def floats(v):
        if isinstance(v, dict):
            for k, x in v.items():
                assert k not in ("seconds", "timestamp", "date")
                yield from floats(x)
        elif isinstance(v, list):
            for x in v:
                yield from floats(x)
        elif isinstance(v, float):
            yield v

    values = list(floats(data))
    assert values and all(x == float(f"{x:.12g}") for x in values)


def test_reports_are_deterministic(tmp_path):
    a = collect("linear-scalar", T=6.0, n_random=2, m_search=False)
    b = collect("linear-scalar", T=6.0, n_random=2, m_search=False)
    assert canonical_json(a.data) == canonical_json(b.data)
    assert [f.png for f in a.figures] == [f.png for f in b.figures]


def test_report_engine_is_the_design_s_and_agrees_with_the_numpy_engine(monkeypatch):
    """The reports run on the compiled engine of the design (not of the machine); the figures they print agree
    with the same report on the numpy engine (the reference) far below the printed digits (the engines
    agree to about 1e-14; an envelope fit or a count amplifies nothing here)."""
    import seqpred_verify.report.build as build
    from seqpred_verify.control.examples import get_example

    assert build.report_engine(get_example("pendulum-o1").design, 60.0, 0.01) == "lure"
    assert build.report_engine(get_example("scalar-cubic").design, 40.0, 0.01) == "compiled"  # REPORT_TRACED
    fast = collect("linear-scalar", T=12.0, n_random=2, m_search_random=1)
    monkeypatch.setattr(build, "report_engine", lambda *args: "numpy")
    ref = collect("linear-scalar", T=12.0, n_random=2, m_search_random=1)
    assert fast.data["simulation"]["engine"] == "lure" and ref.data["simulation"]["engine"] == "numpy"
    assert {t["engine"] for t in fast.data["bounds"]["empirical"]["tried"]} == {"lure"}
    for key in ("final_state_norm", "max_state_norm", "final_prediction_error"):
        a, b = fast.data["simulation"][key], ref.data["simulation"][key]
        assert abs(a - b) <= 1e-9 * abs(b), (key, a, b)
    for a, b in zip(fast.data["stages"], ref.data["stages"], strict=True):
        assert a["kind"] == b["kind"] and a["violations_corrected"] == b["violations_corrected"]
        assert abs(a["rate"] - b["rate"]) <= 1e-8 * abs(b["rate"]), (a, b)
    assert fast.data["bounds"]["empirical"]["m_min"] == ref.data["bounds"]["empirical"]["m_min"] is not None


# ------------------------------------------------------------------------------------------ figures


def test_figures_are_nonempty_images_without_dates(built):
    report, paths = built
    assert [f.id for f in report.figures] == ["transient", "prediction", "stages", "property"]
    import matplotlib.image

    for f in report.figures:
        data = pathlib.Path(paths[f.id]).read_bytes()
        assert data == f.png
        chunks = png_chunks(data)
        width, height = struct.unpack(">II", chunks[0][1][:8])
        assert chunks[0][0] == b"IHDR" and width >= 600 and height >= 250
        text = b"".join(body for kind, body in chunks if kind in (b"tEXt", b"iTXt", b"zTXt", b"tIME"))
        assert b"Creation" not in text and b"Software" not in text and not any(k == b"tIME" for k, _ in chunks)
        pixels = matplotlib.image.imread(paths[f.id])
        assert pixels.shape[:2] == (height, width)
        assert pixels[..., :3].std() > 0.05  # not a blank canvas
        assert len(np.unique(pixels[..., :3].reshape(-1, 3), axis=0)) > 50  # lines, text, legends


def test_markdown_links_every_figure(built):
    report, paths = built
    md = pathlib.Path(paths["markdown"]).read_text()
    for f in report.figures:
        assert f"]({f.file})" in md
    for heading in (
        "## Stage errors and decay rates",
        "## Lipschitz bounds",
        "## Stability certificates",
        "## Every assumption's verdict",
        "## Bounds on the number of predictors m",
        "## Property runs",
    ):
        assert heading in md
    assert "| empirical |" in md


def test_progress_off_a_terminal(capsys):
    bar = Progress(3, "case")  # stderr is captured here, not a terminal: the library is quiet by default
    bar.step("one")
    bar.close()
    assert capsys.readouterr().err == ""
    with log_lines():  # the command line's setting: plain log lines, the last step always written
        lines = Progress(4, "case", interval=3600.0)
        lines.step("one")
        lines.step("two")  # within the interval: not written
        lines.step("three", advance=2)
        lines.close()
    written = capsys.readouterr().err.splitlines()
    assert len(written) == 2, written
    assert re.fullmatch(r"case: 1/4 \([0-9.]+ s, ETA [0-9]+ s\) one", written[0])
    assert re.fullmatch(r"case: 4/4 \([0-9.]+ s, ETA 0 s\) three", written[1])
    tty = Progress(2, "case", stream=_Tty())
    tty.step("one")
    tty.close()
    assert "case [############............] 1/2" in tty.stream.getvalue()


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


# ------------------------------------------------------------------------------------------ HTML in Chromium

_PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) { window.__errors.push(String(e.message || e.type)); }, true);
var origError = console.error;
console.error = function () { window.__errors.push('console'); origError.apply(console, arguments); };
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (im) { return !(im.complete && im.naturalWidth > 0 && im.naturalHeight > 0); });
  document.title = 'PROBE images=' + imgs.length + ' broken=' + bad.length + ' errors=' + window.__errors.length;
});
</script>"""


def _open_in_chromium(html_text: str, workdir: pathlib.Path) -> tuple[str, str]:
    """Load a page (with the probe injected first in <head>) headless; return (probe title, stderr)."""
    page = workdir / "page.html"
    page.write_text(html_text.replace("<head>\n", "<head>\n" + _PROBE + "\n", 1))
    profile = workdir / "profile"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=5000",
        "--dump-dom",
        page.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    shutil.rmtree(profile, ignore_errors=True)
    start = proc.stdout.find("<title>")
    title = proc.stdout[start + 7 : proc.stdout.find("</title>", start)] if start >= 0 else ""
    return title, proc.stderr


@pytest.mark.skipif(
    not os.path.exists(CHROMIUM),
    reason="headless check needs Debian's chromium at /usr/bin/chromium (apt-get install -y chromium)",
)
def test_html_opens_in_chromium_with_every_image(built, tmp_path):
    report, paths = built
    text = pathlib.Path(paths["html"]).read_text()
    assert 'src="data:image/png;base64,' in text and "<script" not in text and "http" not in text.split("<body>")[1]
    title, stderr = _open_in_chromium(text, tmp_path)
    assert title == f"PROBE images={len(report.figures)} broken=0 errors=0", (title, stderr[-2000:])
    assert ":CONSOLE" not in stderr, stderr
    # the probe can fail: a broken image and a script error are seen
    bad = text.replace("</body>", '<img src="data:image/png;base64,AAAA" alt="x"><script>nosuch();</script></body>')
    title, stderr = _open_in_chromium(bad, tmp_path)
    assert title == f"PROBE images={len(report.figures) + 1} broken=1 errors=2", title
    assert ":CONSOLE" in stderr


# ------------------------------------------------------------------------------------------ committed reports

PAPER = {
    "pendulum-s1": (1, 2, 4, 1.3**2 * 2),
    "pendulum-s2": (3, 4, 8, 1.3**2 * 4),
    "pendulum-o1": (5, 6, 20, 3.1**2 * 2),
}


@pytest.mark.parametrize("name", ["pendulum-s1", "pendulum-s2", "pendulum-o1", "scalar-cubic"])
def test_committed_reports(name):
    folder = REPO / "reports" / name
    if not (folder / "data.json").exists():
        pytest.skip(f"reports/{name} not generated (run seqpred-verify reproduce)")
    data = json.loads((folder / "data.json").read_text())
    assert validate(data) == []
    for f in data["figures"]:
        assert (folder / f["file"]).stat().st_size > 10_000
    assert (folder / "report.html").exists() and (folder / "report.md").exists()
    if name in PAPER:
        fig_a, fig_b, m, printed = PAPER[name]
        assert [f["paper_figure"] for f in data["figures"][:2]] == [fig_a, fig_b]
        assert data["example"]["parameters"]["m"] == m
        stated = data["bounds"]["design"][0]
        assert stated["kind"] == "stated" and stated["value"] == pytest.approx(printed)  # "m > 1.3^2 x 2" etc.
        lipschitz_f = next(r for r in data["lipschitz"] if r["id"] == "lipschitz.f")
        assert lipschitz_f["lower"] == pytest.approx(1.03, rel=1e-6)  # not the paper's 1
        assert data["simulation"]["status"] == "converged"
        emp = data["bounds"]["empirical"]
        assert emp["m_min"] is not None and emp["m_min"] <= m
    engine = "compiled" if name == "scalar-cubic" else "lure"  # seqpred_verify.report.build.report_engine
    assert data["simulation"]["engine"] == engine
    assert {t["engine"] for t in data["bounds"]["empirical"]["tried"]} == {engine}


# ------------------------------------------------------------------------------------------ wording


def test_wording_comes_from_the_case(built):
    """A case of one's own speaks of its own data; a paper's case of the paper's data and figures."""
    report, _ = built
    own = render_markdown(report)
    assert "Simulation from the case's initial data" in own and "## Transient response and prediction" in own
    assert "the paper" not in own.split("## Stage errors")[0]
    assert "A linear reference system whose rates are known exactly (Lambert W)." in own
    data = copy.deepcopy(report.data)
    data["example"]["from_paper"] = True
    figures = tuple(
        dataclasses.replace(f, paper_figure={"transient": 1, "prediction": 2}.get(f.id)) for f in report.figures
    )
    paper = render_markdown(Report(report.name, data, figures))
    assert "Simulation from the paper's initial data" in paper
    assert "## The paper's figures reproduced (Figs. 1, 2)" in paper
    assert "with the paper's initial data and 3 random histories" in paper
