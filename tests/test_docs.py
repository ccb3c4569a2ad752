"""The documentation site (mkdocs + mkdocstrings) builds in strict mode and contains the API reference; every
"docs/physics.md §…" citation in the code names a section that the notes have.

`mkdocs build --strict` turns every warning into a failure: a docstring section that does not parse, a broken link
or cross-reference. The build reads the source statically (Griffe), so it needs no JAX computation and takes a few
seconds.
"""

import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# One page per public namespace, and a few names each page must document.
EXPECTED = {
    "api/jaxfiber": ["jaxfiber.solve_mobility", "jaxfiber.FlexibleFiber", "jaxfiber.simulate", "jaxfiber.Stretch"],
    "api/geometry": ["jaxfiber.geometry.FiberState", "jaxfiber.geometry.straight_positions"],
    "api/energy": ["jaxfiber.energy.Bend", "jaxfiber.energy.Twist"],
    "api/forces": ["jaxfiber.forces.NonSlip", "jaxfiber.forces.generalized_forces"],
    "api/flow": ["jaxfiber.flow.LinearFlow", "jaxfiber.flow.simple_shear"],
    "api/hydro": ["jaxfiber.hydro.solve_mobility", "jaxfiber.hydro.ForceTorqueStresslet", "jaxfiber.hydro.fts_matrix"],
    "api/dynamics": ["jaxfiber.dynamics.FlexibleFiber", "jaxfiber.dynamics.psm_stiffness"],
    "api/integrate": ["jaxfiber.integrate.simulate", "jaxfiber.integrate.Problem"],
    "api/analysis": ["jaxfiber.analysis.trajectory_rheology", "jaxfiber.analysis.classify_orbit"],
    "api/scene": ["jaxfiber.scene.build", "jaxfiber.scene.load_scene", "jaxfiber.scene.Scene"],
    "api/io": ["jaxfiber.io.read_output", "jaxfiber.io.read_sweep"],
    "api/apps": ["jaxfiber.apps.run_scene", "jaxfiber.apps.fit", "jaxfiber.apps.sweep"],
}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    out = tmp_path_factory.mktemp("site")
    command = [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml")]
    proc = subprocess.run(
        [*command, "-d", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    return out


@pytest.mark.parametrize("page", sorted(EXPECTED))
def test_api_page_documents_its_names(site, page):
    html = (site / page / "index.html").read_text(encoding="utf-8")
    for name in EXPECTED[page]:
        assert f'id="{name}"' in html, f"{name} is not documented on {page}"


def test_math_is_rendered_and_physics_notes_are_in_the_site(site):
    physics = (site / "physics" / "index.html").read_text(encoding="utf-8")
    assert 'class="arithmatex"' in physics
    for heading in ("2.4", "3.6", "4."):  # sections the code cites
        assert f">{heading} " in physics
    flow = (site / "api" / "flow" / "index.html").read_text(encoding="utf-8")
    assert 'class="arithmatex"' in flow  # docstring math ($…$) goes through the same extension
    assert (site / "index.html").is_file()


def test_physics_citations_name_existing_sections():
    notes = (ROOT / "docs" / "physics.md").read_text(encoding="utf-8")
    sections = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", notes, flags=re.M))
    cited = {}
    for folder in ("jaxfiber", "tests", "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            for m in re.finditer(r"physics\.md ((?:§\d+(?:\.\d+)?(?:[–-]§?\d+(?:\.\d+)?)?(?:, )?)+)", text):
                for number in re.findall(r"\d+(?:\.\d+)?", m.group(1)):
                    cited.setdefault(number, str(path.relative_to(ROOT)))
    assert cited, "no citations found"
    missing = {number: where for number, where in cited.items() if number not in sections}
    assert not missing, f"cited sections missing from docs/physics.md: {missing}"
