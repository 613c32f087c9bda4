"""The README's Python snippets run as written and give the numbers it quotes."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

from msopt.flutter import compare_flutter

README = Path(__file__).resolve().parents[1] / "README.md"


def _check_first(ns):  # HA145B, m = 6: ALS, free-root NLP, Roger
    assert ns["als"].eps_total == pytest.approx(0.15255, abs=5e-6)
    assert ns["als"].status == "cycle cap"
    assert ns["nlp"].eps_total == pytest.approx(0.07573, abs=5e-6)
    assert ns["nlp"].solver_status == "Solve_Succeeded"
    assert ns["nlp"].root_activity[:2] == ["free", "coalesced with next"]
    assert ns["rog"].eps_total == pytest.approx(0.0061, abs=5e-5)
    assert ns["rog"].n_lag_states == 60
    assert Path("fit.npz").is_file()


def _check_spec(ns):  # run_fit with the defaults: the free-root NLP of fit_nlp above
    assert ns["res"].eps_total == pytest.approx(ns["nlp"].eps_total, rel=1e-12)
    assert ns["res"].als_eps_total == pytest.approx(0.15255, abs=5e-6)
    assert ns["spec"].free and ns["spec"].method == "nlp"
    assert ns["msg"] == "fit max_iter = 5 applies to method nlp, not 'als'"


def _check_custom(ns):
    assert ns["fit"].success
    assert ns["fit"].eps_total == pytest.approx(0.44800, abs=5e-6)
    assert max(ns["fit"].extra_violations.values()) < 1e-8


def _check_physical(ns):  # each group's largest weighted term is 1 (Eq. 35-36)
    assert ns["phys"].weighted_magnitudes().max() == pytest.approx(1.0, abs=1e-12)
    assert ns["phys"].eps_total == pytest.approx(0.00181, abs=5e-6)


def _check_free_free(ns):  # fighter (recorded; rigid branches checked in test_free_free)
    pk = ns["pk"]
    assert [pk.branch_names[j] for j in pk.rigid_branches] == ["plunge (neutral)",
                                                                "short period"]
    sp = pk.roots[0, pk.rigid_branches[1]]
    assert sp.real == pytest.approx(-2.492, abs=5e-4)  # the README's digits
    assert sp.imag == pytest.approx(5.457, abs=5e-4)
    assert pk.first()["speed"] == pytest.approx(282.61, abs=5e-3)
    assert pk.divergence[0]["speed"] == pytest.approx(381.10, abs=5e-3)


def _check_preserve(ns):  # HA145B m = 4: the p-k flutter points kept exactly
    assert ns["fit"].eps_total == pytest.approx(0.2041, abs=5e-5)
    assert max(ns["fit"].extra_violations.values()) < 1e-8
    h, V = ns["h"], ns["V"]
    err = compare_flutter(ns["ss"].first(),
                          ns["pk_flutter"](h.aero, h.structure, h.rho, V).first())
    assert abs(err["speed_pct"]) < 0.05 and abs(err["frequency_pct"]) < 0.05


def _check_state_space(ns):  # typical section with flap; NASA TP-2015-218765: 173.26 ft/s
    assert ns["pk"].first()["speed"] == pytest.approx(173.263, abs=5e-4)
    err = compare_flutter(ns["ss"].first(), ns["pk"].first())
    assert abs(err["speed_pct"]) < 0.05 and abs(err["frequency_pct"]) < 0.05
    assert ns["model"].input_labels == ("delta[beta]", "delta_dot[beta]",
                                        "delta_ddot[beta]")
    assert ns["model"].output_labels == ("pitch_rate", "hinge[hinge]")


CHECKS = [("fit_roger(", _check_first), ("run_fit(", _check_spec), ("Custom(", _check_custom),
          ("PhysicalWeighting(", _check_physical), ('"fighter"', _check_free_free),
          ("PreserveFlutter(", _check_preserve), ("ase_model(", _check_state_space)]


def test_readme_python_snippets_run_and_give_the_quoted_numbers(tmp_path, monkeypatch):
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)
    assert len(blocks) == len(CHECKS)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    done = []
    for code in blocks:  # in order, one namespace: later snippets use earlier imports
        with contextlib.redirect_stdout(io.StringIO()):
            exec(compile(code, str(README), "exec"), ns)  # noqa: S102
        for marker, check in CHECKS:
            if marker in code:
                check(ns)
                done.append(check)
    assert done == [c for _, c in CHECKS]
