"""Settings (idopt/settings.py): one pydantic-settings object, read by the scenario loader too, so
a ``.env`` file counts for the folders; a changed variable is seen without clearing a cache."""

from pathlib import Path

import pytest

from idopt.api.config import ServiceSettings
from idopt.scenario import ScenarioError, load_scenario, parse_scenario, reference_dir, scenarios_dir
from idopt.settings import REPO_ROOT, Settings, get_settings

from .conftest import SCENARIOS


@pytest.fixture
def clean_environment(monkeypatch, tmp_path):
    """No IDOPT_ variables and a working directory without a .env file."""
    for name in ("IDOPT_SCENARIOS_DIR", "IDOPT_REFERENCE_DIR", "IDOPT_TOKENS", "IDOPT_PORT"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_defaults_are_the_repositorys_folders(clean_environment):
    assert scenarios_dir() == REPO_ROOT / "scenarios" == SCENARIOS
    assert reference_dir() == REPO_ROOT.parent / "shared" / "reference"


def test_a_dot_env_file_sets_the_loaders_folders(clean_environment):
    own = clean_environment / "mine"
    own.mkdir()
    (own / "tiny.yaml").write_text("name: tiny\ncase: cstr\nmethod: paper\ncycles: 3\n")
    (clean_environment / ".env").write_text(f"IDOPT_SCENARIOS_DIR={own}\nIDOPT_REFERENCE_DIR={own}/ref\n")
    assert scenarios_dir() == own and reference_dir() == own / "ref"
    assert load_scenario("tiny").cycles == 3  # a named scenario of the .env folder
    with pytest.raises(ScenarioError, match=f"needs the reference data .*: no folder {own}/ref;"):
        load_scenario(SCENARIOS / "cstr_as_coded.yaml")  # reference files resolve in the .env folder


def test_a_changed_variable_is_seen_at_once(clean_environment, monkeypatch):
    first = get_settings()
    assert get_settings() is first  # read once per environment
    monkeypatch.setenv("IDOPT_REFERENCE_DIR", "/somewhere/else")
    assert reference_dir() == get_settings().reference_dir == Path("/somewhere/else")
    monkeypatch.delenv("IDOPT_REFERENCE_DIR")
    assert get_settings() is first


def test_the_service_settings_are_the_same_object_extended(clean_environment, monkeypatch):
    token = "t-0123456789abcdefghij"
    (clean_environment / ".env").write_text(
        f'IDOPT_TOKENS={{"{token}": "viewer"}}\nIDOPT_SCENARIOS_DIR=/srv/scenarios\n'
    )
    monkeypatch.setenv("IDOPT_PORT", "9001")
    service = get_settings(ServiceSettings)
    assert isinstance(service, Settings)
    assert (service.port, service.tokens[token].name, str(service.scenarios_dir)) == (9001, "viewer", "/srv/scenarios")
    assert get_settings().scenarios_dir == service.scenarios_dir


def test_a_scenario_can_be_parsed_against_given_settings(clean_environment):
    data = {"name": "x", "case": "cstr", "method": "as_coded"}
    elsewhere = Settings(reference_dir=clean_environment / "nowhere")
    with pytest.raises(ScenarioError, match="nowhere"):
        parse_scenario(data, "x", settings=elsewhere)
