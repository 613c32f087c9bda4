"""msopt build: problem files, outputs, report, and the CLI's bad-input handling."""

import base64
import html.parser
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.io import loadmat

import problems
from msopt.build import build
from msopt.problemfile import ProblemFileError, parse_spec

PROBLEM_DIR = Path(problems.__file__).parent
# references: docs/references.md (NASA TP-2015-218765 App. C; HA145B independent p-k)
# pk_tol: the reference's digits; ss_tol_pct: the README's figure for the bundled files'
# free fits (state-space flutter within 0.3 % of p-k in speed and frequency; the typical
# sections within 0.1 %)
REF = {
    "typical_section": {"pk": 173.26, "pk_tol": 5e-5, "ss_tol_pct": 0.1},
    "typical_section_flap": {"pk": 173.26, "pk_tol": 5e-5, "ss_tol_pct": 0.1},
    "ha145b": {"pk": 12709.0, "pk_tol": 1e-4, "ss_tol_pct": 0.3},
    "goland": {"pk": 136.98, "pk_tol": 5e-4, "ss_tol_pct": 0.3},
    # roll_wing: this project's own structure, p-k value recorded in test_problems.py;
    # its physical weights (rigid-body normaliser, README "Physical weighting") give
    # -0.09 % in speed and +0.31 % in frequency: the frequency within 0.35 %
    "roll_wing": {"pk": 8028.4, "pk_tol": 1e-5, "ss_tol_pct": 0.3, "freq_tol_pct": 0.35},
    # fighter and transport: this project's own structures, p-k recorded in
    # test_problems.py and test_transport.py (the transport checked there against an
    # independent k-method)
    "fighter": {"pk": 282.61, "pk_tol": 2e-5, "ss_tol_pct": 0.3},
    "transport": {"pk": 256.77, "pk_tol": 2e-5, "ss_tol_pct": 0.3},
}


@pytest.fixture(scope="module", params=sorted(REF))
def built(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    res = build(PROBLEM_DIR / f"{request.param}.toml", out=out)
    return request.param, out, res


def test_summary_matches_references(built):
    name, out, res = built
    s = json.loads((out / "summary.json").read_text())
    ref = REF[name]
    pk = s["flutter"]["pk"]["flutter"][0]
    assert pk["speed"] == pytest.approx(ref["pk"], rel=ref["pk_tol"])
    if ref["ss_tol_pct"] is not None:
        assert abs(s["flutter"]["error_pct"]["speed_pct"]) < ref["ss_tol_pct"]
        freq_tol = ref.get("freq_tol_pct", ref["ss_tol_pct"])
        assert abs(s["flutter"]["error_pct"]["frequency_pct"]) < freq_tol
    assert s["checks"]["frequency_response_max_rel_error"] < 1e-9
    assert s["fit"]["success"] and s["fit"]["solver_status"] == "Solve_Succeeded"
    assert s["fit"]["eps_total"] <= s["fit"]["als_eps_total"]
    for key in ("numpy", "scipy", "casadi", "control", "msopt"):
        assert key in s["versions"]


def test_summary_json_is_the_typed_result_summary(built):
    """summary.json is derived from the frozen BuildResult; the build's compare sweep
    reuses the p-k baseline instead of computing it again."""
    import dataclasses

    from msopt.build import _json_default

    name, out, res = built
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(res.summary, default=_json_default))
    assert on_disk["fit_spec"]["method"] == res.spec.fit.method == res.fit.method
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.fit = None
    first = res.pk.first()
    assert first.speed == first["speed"] and dict(first) == first.to_dict()
    if res.comparison is not None and res.comparison.baseline is not None:
        assert res.comparison.baseline is first
        row = res.comparison.rows[0]
        assert row.eps_total == row["eps_total"] and row.to_dict()["m"] == row.m


def test_every_output_written(built):
    name, out, res = built
    files = ["fit.npz", "model.npz", "model.mat", "summary.json", "report.html",
             "figures/fit_curves.png", "figures/column_errors.png", "figures/vg_vf.png"]
    if REF[name]["ss_tol_pct"] is not None:
        files.append("figures/root_locus.png")
    for f in files:
        assert (out / f).is_file(), f
    if name == "typical_section":
        assert (out / "figures/compare.png").is_file()
    if name == "typical_section_flap":
        assert (out / "closed_loop.npz").is_file()


def test_exports_reproduce_summary_eigenvalues(built):
    _, out, _ = built
    s = json.loads((out / "summary.json").read_text())
    ref = np.array([complex(a, b) for a, b in s["model"]["eigenvalues"]])
    m = loadmat(out / "model.mat")
    z = np.load(out / "model.npz")
    for A in (m["A"], z["A"]):
        ev = np.linalg.eigvals(A)
        ev = ev[np.lexsort((ev.real, ev.imag))]
        np.testing.assert_allclose(ev, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert [str(x[0]) for x in m["state_labels"].ravel()] == s["model"]["state_labels"]


class _Images(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.srcs.append(dict(attrs).get("src", ""))


def test_report_images_all_decode(built):
    """Every <img> of report.html is an embedded PNG that decodes (an HTML parser plus
    image decoding; see test_report_in_headless_chromium for the browser check)."""
    _, out, _ = built
    p = _Images()
    p.feed((out / "report.html").read_text())
    assert len(p.srcs) >= 3
    for src in p.srcs:
        assert src.startswith("data:image/png;base64,")
        img = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
        img.load()
        assert img.size[0] > 100 and img.size[1] > 100


# CI (.ci/run) installs Chromium and sets MSOPT_REQUIRE_CHROMIUM=1: there a missing browser
# fails the test; a local run without it skips
NEED_BROWSER = os.environ.get("MSOPT_REQUIRE_CHROMIUM") == "1"


@pytest.mark.skipif(shutil.which("chromium") is None and not NEED_BROWSER,
                    reason="Debian chromium not installed")
def test_report_in_headless_chromium(built, tmp_path):
    """Render report.html in headless Chromium; a probe script added to a copy of the
    page counts, after load, the images that did not decode (naturalWidth == 0)."""
    _, out, _ = built
    probe = ("<script>window.addEventListener('load', () => {const i = [...document.images];"
             "document.body.setAttribute('data-img-total', i.length);"
             "document.body.setAttribute('data-img-broken',"
             " i.filter(x => !(x.complete && x.naturalWidth > 0)).length);});</script>")
    page = tmp_path / "report_probe.html"
    page.write_text((out / "report.html").read_text().replace("</body>", probe + "</body>"))
    dump = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={tmp_path / 'prof'}", "--virtual-time-budget=5000",
         "--dump-dom", page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120)
    assert dump.returncode == 0, dump.stderr[-2000:]

    total = re.search(r'data-img-total="(\d+)"', dump.stdout)
    broken = re.search(r'data-img-broken="(\d+)"', dump.stdout)
    assert total and broken, dump.stdout[:500]
    assert int(total.group(1)) >= 3 and int(broken.group(1)) == 0


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "msopt", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ('[data]\nsource = "nowhere"\n', "'nowhere' is neither a bundled problem"),
        ('[data]\nsource = "missing.npz"\n', "missing.npz: no such file"),
        ('[data\nsource = "ha145b"\n', "TOML syntax error"),
        ('[data]\nsource = "ha145b"\n[fit]\nlag = 4\n', "unknown key 'fit.lag' (line 4)"),
        ('[data]\nsource = "ha145b"\n[fit]\nlags = "four"\n',
         "'fit.lags' (line 4) must be an integer, got str 'four'"),
        ('[data]\nsource = "ha145b"\n\n[[sensors]]\nname = "a"\npsi = [1.0]\n',
         "[[sensors]] 'a': psi has 1 entries, the table has n_s = 10 modes"),
    ],
)
def test_cli_bad_input(tmp_path, text, message):
    r = run("build", write(tmp_path, text), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2, r.stdout
    assert message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


# fast builds (about a second each): two lag states, no figures or report
FAST = '[fit]\nlags = 2\n[output]\nfigures = false\nreport = false\n'
SECTION = '[data]\nsource = "typical_section"\n' + FAST
FLAP = ('[data]\nsource = "typical_section_flap"\n' + FAST
        + '[[sensors]]\nname = "pitch_rate"\npsi = [0.0, 1.0]\nkind = "velocity"\n'
        '[[actuators]]\nsurface = "beta"\nreal_pole = 100.0\nomega = 150.0\nzeta = 0.6\n'
        '[control]\ngains = [[-0.01]]\n')


def files_of(d):
    """Every file below ``d``, relative, with its content."""
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file()}


def siblings(out):
    """What lies beside ``out`` besides the problem files: no lock, fresh or old
    directory may stay behind a build."""
    return sorted(p.name for p in out.parent.iterdir() if p.suffix != ".toml")


def test_failed_step_keeps_what_was_written(tmp_path):
    """A step that fails after the fit keeps the fit and the model, in DIR.incomplete,
    and leaves the previous complete DIR as it was: the state-space flutter step (the
    sweep starts above the flutter speed, 173 ft/s, which only the analysis can tell).
    The p-k baseline runs before the fit, so there a failure costs no fit and writes
    nothing; inputs that can be checked are checked before both (test_bad_inputs.py)."""
    out = tmp_path / "out"
    assert run("build", write(tmp_path, SECTION, "ok.toml"), "--out", str(out),
               "--quiet").returncode == 0
    before = files_of(out)
    assert "summary.json" in before
    text = SECTION + '[flight]\nvelocities = [180.0, 200.0, 220.0]\n'
    r = run("build", write(tmp_path, text + '[flutter]\nmethods = ["statespace"]\n'), "--out",
            str(out), "--quiet")
    assert r.returncode == 2 and "flutter (state space): the first point" in r.stderr
    assert (f"the files made so far (fit.npz, model.npz, model.mat) are in "
            f"'{out}.incomplete'; '{out}' (the previous build) is untouched") in r.stderr
    assert files_of(out) == before
    assert sorted(files_of(tmp_path / "out.incomplete")) == ["fit.npz", "model.mat",
                                                             "model.npz"]
    assert siblings(out) == ["out", "out.incomplete"]
    # the next complete build removes the older DIR.incomplete
    assert run("build", write(tmp_path, SECTION, "ok.toml"), "--out", str(out),
               "--quiet").returncode == 0
    assert siblings(out) == ["out"]
    r = run("build", write(tmp_path, text), "--out", str(tmp_path / "pk"), "--quiet")
    assert r.returncode == 2 and "flutter (p-k on the table): the first speed" in r.stderr
    assert "incomplete" not in r.stderr
    assert siblings(out) == ["out"]  # no pk, no pk.incomplete


def test_rebuild_of_another_problem_leaves_nothing_of_the_first(tmp_path):
    """A build replaces its directory as a whole: the closed loop and the figures of an
    earlier build that this one does not make are gone; the result names the final
    paths."""
    out = tmp_path / "out"
    first = build(parse_spec(FLAP.replace("figures = false", "figures = true")), out=out)
    assert (out / "closed_loop.npz").is_file() and (out / "figures/vg_vf.png").is_file()
    assert first.out_dir == out and all(p.is_file() and p.parent in (out, out / "figures")
                                        for p in first.outputs.values())
    res = build(parse_spec(SECTION), out=out)
    assert sorted(files_of(out)) == ["fit.npz", "model.mat", "model.npz", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["source"] == "typical_section"
    assert res.out_dir == out
    assert res.outputs == {"fit": out / "fit.npz", "model_npz": out / "model.npz",
                           "model_mat": out / "model.mat", "summary": out / "summary.json"}
    assert siblings(out) == ["out"]


def test_a_directory_with_other_files_is_not_replaced(tmp_path):
    """Replacing a directory as a whole would lose files that are not a build's: such a
    directory (or the current one) is refused before any work."""
    from msopt.build import BuildError

    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(BuildError, match=re.escape(f"output: '{out}' holds files a build "
                                                   f"does not write (notes.txt)")) as info:
        build(parse_spec(SECTION), out=out)
    assert info.value.step == "output"
    assert files_of(out) == {"notes.txt": b"mine"} and siblings(out) == ["notes"]
    r = run("build", write(tmp_path, SECTION), "--out", ".", "--quiet", cwd=out)
    assert r.returncode == 2 and "is the current directory or contains it" in r.stderr
    assert files_of(out) == {"notes.txt": b"mine"}


def hold_lock(out):
    """Take ``out``'s lock as a build does (flock on DIR.lock, the process id inside)."""
    import fcntl

    fd = os.open(out.with_name(out.name + ".lock"), os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def test_a_build_into_a_locked_directory_is_refused(tmp_path):
    """While another process holds DIR.lock, a build is refused at once (status 2 from the
    command line, BuildError step "output" from Python), naming the directory and the
    process, and changes nothing; the file a lock leaves behind locks nothing."""
    import time

    from msopt.build import BuildError

    out = tmp_path / "out"
    build(parse_spec(SECTION), out=out)
    before = files_of(out)
    fd = hold_lock(out)
    busy = f"output: '{out}' is being written by another msopt run (process {os.getpid()}"
    try:
        t = time.perf_counter()
        r = run("build", write(tmp_path, FLAP), "--out", str(out), "--quiet")
        assert r.returncode == 2 and busy in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and time.perf_counter() - t < 30
        with pytest.raises(BuildError) as info:
            build(parse_spec(FLAP), out=out)
        assert info.value.step == "output" and busy in str(info.value)
        assert files_of(out) == before and siblings(out) == ["out", "out.lock"]
    finally:
        os.close(fd)  # as a build killed with its lock held: the file stays
    res = build(parse_spec(FLAP), out=out)
    assert res.closed_loop is not None and (out / "closed_loop.npz").is_file()
    assert siblings(out) == ["out"]


def test_a_killed_build_leaves_no_lock(tmp_path):
    """A build running in another process is seen by its lock (its process id in the
    refusal); killed, it leaves a lock file and a fresh directory, neither of which stops
    the next build, which removes both."""
    import signal
    import time

    from msopt.build import BuildError

    out = tmp_path / "out"
    lock = tmp_path / "out.lock"
    slow = FLAP.replace("lags = 2", "lags = 4").replace("figures = false", "figures = true")
    p = subprocess.Popen([sys.executable, "-m", "msopt", "build", write(tmp_path, slow),
                          "--out", str(out), "--quiet"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        t = time.perf_counter()
        while not (lock.exists() and lock.read_text().strip() == str(p.pid)):
            assert p.poll() is None and time.perf_counter() - t < 60, p.stderr.read()
            time.sleep(0.01)
        with pytest.raises(BuildError, match=rf"is being written by another msopt run "
                                             rf"\(process {p.pid}"):
            build(parse_spec(SECTION), out=out)
    finally:
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=60)
    (tmp_path / ".out.tmp-0badc0de").mkdir()  # as a build killed while writing leaves
    assert lock.exists()
    build(parse_spec(SECTION), out=out)
    assert siblings(out) == ["out"] and not (tmp_path / ".out.tmp-0badc0de").exists()
    assert json.loads((out / "summary.json").read_text())["source"] == "typical_section"


def check_one_build(out):
    """Every file of ``out`` comes from the build its summary.json describes: the file
    list, the fit's table size, the model's inputs and eigenvalues, the closed loop."""
    s = json.loads((out / "summary.json").read_text())
    assert sorted(files_of(out)) == sorted([*s["outputs"].values(), "summary.json"])
    fit = np.load(out / "fit.npz")
    assert fit["data_Q"].shape[1:] == (s["table"]["n_rows"], s["table"]["n_cols"])
    z = np.load(out / "model.npz")
    assert list(z["input_labels"]) == s["model"]["input_labels"]
    ev = np.linalg.eigvals(z["A"])
    ref = np.array([complex(a, b) for a, b in s["model"]["eigenvalues"]])
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(ref), rtol=1e-9,
                               atol=1e-9 * np.abs(ref).max())
    assert (out / "closed_loop.npz").is_file() == (s["source"] == "typical_section_flap")
    return s["source"]


@pytest.mark.parametrize("delay", [0.0, 1.0, 1.8])
def test_concurrent_builds_never_mix(tmp_path, delay):
    """Two builds of different problems into one directory, the second started
    ``delay`` s after the first, in both orders: each ends built or refused (status 2,
    naming the other), and the directory is one build's outputs, with nothing beside."""
    import time

    out = tmp_path / "out"
    texts = [write(tmp_path, SECTION, "a.toml"), write(tmp_path, FLAP, "b.toml")]
    sources = dict(zip(texts, ["typical_section", "typical_section_flap"], strict=True))
    for order in (texts, texts[::-1]):
        procs = []
        for i, text in enumerate(order):
            if i:
                time.sleep(delay)
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "msopt", "build", text, "--out", str(out), "--quiet"],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
        errs = [p.communicate(timeout=300)[1] for p in procs]
        codes = [p.returncode for p in procs]
        assert 0 in codes and set(codes) <= {0, 2}, errs
        for c, e in zip(codes, errs, strict=True):
            assert c == 0 or "is being written by another msopt run (process" in e, e
        built_ = [sources[t] for t, c in zip(order, codes, strict=True) if c == 0]
        source = check_one_build(out)
        # one built: its outputs; both (one after the other): the last one's
        assert source == built_[0] if len(built_) == 1 else source in built_
        assert siblings(out) == ["out"]


def test_cli_inconsistent_sizes(tmp_path):
    p = problems.load("typical_section")
    np.savez(tmp_path / "bad.npz", k=p.aero.k, Q=p.aero.Q, b=1.0, n_s=2, n_g=1,
             M=np.eye(3), K=np.eye(3))
    r = run("build", write(tmp_path, f'[data]\nsource = "{tmp_path / "bad.npz"}"\n'), "--quiet",
            "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "structure has 3 modes" in r.stderr


def test_cli_unwritable_output(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")  # a file where the output directory should go
    r = run("build", str(PROBLEM_DIR / "typical_section_flap.toml"), "--out",
            str(blocker / "out"), "--quiet")
    assert r.returncode == 2 and "output: cannot write to" in r.stderr


def test_cli_missing_problem_file(tmp_path):
    r = run("build", str(tmp_path / "nope.toml"))
    assert r.returncode == 2 and "no such problem file" in r.stderr


def test_cli_default_build(tmp_path):
    """No PROBLEM: the bundled default (HA145B) into ./msopt-out."""
    r = run("build", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "msopt-out" / "summary.json").read_text())
    assert s["source"] == "ha145b" and s["fit"]["n_lag_states"] == 6


def test_parse_errors_name_key_and_line():
    with pytest.raises(ProblemFileError, match=r"unknown key 'flight.speed' \(line 4\)"):
        parse_spec('[data]\nsource = "x"\n[flight]\nspeed = 3\n')
    with pytest.raises(ProblemFileError, match=r"\[data\] needs 'source'"):
        parse_spec("[data]\nb = 1.0\n")
    with pytest.raises(ProblemFileError, match=r"'fit.method' \(line 4\): fit method must be "
                                               r"one of nlp, als, roger, got 'pade'"):
        parse_spec('[data]\nsource = "x"\n[fit]\nmethod = "pade"\n')


def test_build_steps_one_by_one_give_the_build(tmp_path):
    """The named steps of msopt.build, called in turn from Python, give the same fit,
    model and flutter points as build() (deterministic: same inputs, same numbers)."""
    from msopt.build import (
        BuildResult,
        checks_step,
        fit_step,
        load_step,
        model_step,
        outputs_step,
        pk_step,
    )
    from msopt.problemfile import load_spec

    spec = load_spec(PROBLEM_DIR / "typical_section_flap.toml")
    ref = build(spec, out=tmp_path / "a")

    def quiet(step, done, total, detail=""):
        return None

    inputs = load_step(spec, quiet)
    fit = fit_step(spec, inputs, quiet)
    pk = pk_step(spec, inputs, quiet)
    model, cl = model_step(spec, inputs, fit, quiet)
    checks = checks_step(spec, inputs, fit, pk, quiet)
    res = outputs_step(BuildResult(spec=spec, inputs=inputs, fit=fit, model=model,
                                   closed_loop=cl, pk=pk, out_dir=tmp_path / "b", **checks),
                       quiet)
    assert fit.eps_total == ref.fit.eps_total
    np.testing.assert_array_equal(model.A, ref.model.A)
    np.testing.assert_array_equal(cl.A, ref.closed_loop.A)
    assert pk.first() == ref.pk.first() and res.statespace.first() == ref.statespace.first()
    assert res.flutter_error == ref.flutter_error
    assert sorted(res.outputs) == sorted(ref.outputs)
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["fit"]["eps_total"] == \
        ref.summary["fit"]["eps_total"]
