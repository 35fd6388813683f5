"""The reproduce pipeline on a small grid: a table value against an independent computation,
and every number of the prose against the computed tables."""
import json
import re

import numpy as np
import pytest

from ctr_estimator.prb import fit_prb
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube
from ctr_tools.reproduce import PARTS, QUICK, run_part
from ctr_tools.reproduce.ch2 import ctr_loads
from ctr_tools.reproduce.ch3 import table31_loads
from ctr_tools.reproduce.common import json_safe, lookup

CODE = re.compile(r"`[^`]*`")
REF_NUMBER = r"\(?\d+(?:\.\d+)*\)?"
REFERENCE = re.compile(r"\b(?:Eqs?\.|Tables?|Figs?\.|Ch\.|Chapters?|Algorithms?|Remark)\s*"
                       + REF_NUMBER + r"(?:\s*(?:/|-|,|and)\s*" + REF_NUMBER + r")*")
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def prose_numbers(markdown):
    """Numbers of the prose: not tables, headings, code spans or Eq./Table/Fig. labels."""
    for line in markdown.splitlines():
        if line.startswith(("|", "#")):
            continue
        yield from NUMBER.findall(REFERENCE.sub(" ", CODE.sub(" ", line)))


def untraced_numbers(section):
    """Numbers in the prose that the chapter did not format from its tables (or as given)."""
    known = section.prose.texts()
    return sorted({n for n in prose_numbers(section.markdown) if n not in known})


def mismatched_numbers(section, tables_json):
    """Computed prose numbers that tables.json does not give back."""
    bad = []
    for path, spec, scale, text in section.prose.computed:
        value = lookup(tables_json, path)
        if format(value if scale == 1.0 else value * scale, spec) != text:
            bad.append((path, text))
    return bad


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    sections = [s for name in PARTS for s in run_part(name, out, QUICK, progress=False)]
    return out, sections


def test_every_prose_number_is_a_computed_or_given_figure(report):
    _, sections = report
    for section in sections:
        assert untraced_numbers(section) == []
        tables_json = json.loads(json.dumps(json_safe(section.tables)))
        assert mismatched_numbers(section, tables_json) == []
    assert sum(len(s.prose.computed) for s in sections) > 80


def test_the_prose_check_fails_on_a_typed_or_stale_number(report):
    _, sections = report
    section = sections[1]                     # Ch. 3
    typed = "0.26317"
    assert typed not in section.prose.texts()
    section_typed = type(section)(section.markdown + f"\nOurs {typed} at n = 20.\n",
                                  section.tables, section.prose)
    assert typed in untraced_numbers(section_typed)
    stale = json.loads(json.dumps(json_safe(section.tables)))
    stale["3.1"]["proposed"]["wrench_3x3"][0] *= 1.1
    assert ("3.1/proposed/wrench_3x3/0",) == tuple(
        {path for path, _ in mismatched_numbers(section, stale)})


def test_table_3_1_force_reading_against_an_independent_computation(report):
    """Constant stiffness, 2 x 2 force reading: numpy pinv of the position rows of J."""
    _, sections = report
    tube = inner_tube()
    loads = table31_loads(QUICK).wrenches
    tips = solve_rod(tube, loads[:, 0], loads[:, 1], loads[:, 2], steps=128).tip
    deflection = (tips - solve_rod(tube, steps=128).tip)[:, :2]
    model = fit_prb(tube, QUICK.table31_dof, ctr_loads(QUICK)).model
    jac = model.jacobian(model.rest_angles)[:2]
    stiffness = np.linalg.pinv(jac.T) @ np.diag(model.stiffness) @ np.linalg.pinv(jac)
    error = np.abs(deflection @ stiffness.T - loads[:, :2]).mean(axis=0)
    expected = error / np.abs(loads[:, :2]).max(axis=0) * 100
    np.testing.assert_allclose(sections[1].tables["3.1"]["constant"]["force_2x2"], expected,
                               rtol=1e-8)
    # the 3 x 3 reading is a different number
    assert not np.allclose(sections[1].tables["3.1"]["constant"]["wrench_3x3"], expected,
                           rtol=1e-2)


def test_the_pngs_are_written(report):
    out, _ = report
    names = {p.name for p in out.glob("*.png")}
    assert {"fig2_4_shapes.png", "fig3_4_eta_sweep.png",
            "closed_loop_case1-soft-a_proposed.png"} <= names
