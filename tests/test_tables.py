"""The light tables that front ends are built from (options, formats, the service's settings)
and the types declared from them: each declares exactly its table, or the import fails."""

import dataclasses
import os

import pytest

from pimech import formats, io, option_table, options
from pimech.options import AnalysisOptions


def test_analysis_options_declare_exactly_the_option_table(monkeypatch):
    scalar = [f for f in dataclasses.fields(AnalysisOptions) if "spec" in f.metadata]
    assert [(f.name, f.default, f.metadata["spec"]) for f in scalar] == \
        [(o.name, o.default, o.spec) for o in option_table.OPTION_FIELDS]
    options._check_table()
    monkeypatch.setattr(options, "OPTION_FIELDS", option_table.OPTION_FIELDS[::-1])
    with pytest.raises(TypeError, match="option table"):
        options._check_table()
    monkeypatch.setattr(options, "OPTION_FIELDS", option_table.OPTION_FIELDS[:-1])
    with pytest.raises(TypeError, match="option table"):
        options._check_table()


def test_every_format_has_its_reader_and_its_description():
    assert tuple(io.LOADERS) == formats.FORMATS == io.FORMATS
    for name, fmt in formats.MODEL_FORMATS.items():
        loader = io.LOADERS[name]
        assert (loader.name, loader.description, loader.holds, loader.media_types) == \
            (fmt.name, fmt.description, fmt.holds, fmt.media_types)
        assert callable(loader.read)
    assert io.MEDIA_TYPES == formats.MEDIA_TYPES and set(io.MESH_FORMATS) == {"ply", "obj", "stl", "off", "glb", "gltf"}


def test_settings_declare_exactly_the_settings_table(monkeypatch):
    config = pytest.importorskip("pimech_service.core.config")
    table = pytest.importorskip("pimech_service.core.setting_table")
    for variable in [k for k in os.environ if k.startswith("PIMECH_")]:
        monkeypatch.delenv(variable)  # the defaults, not this machine's settings
    settings = config.Settings()
    for setting in table.SETTINGS:
        field = config.Settings.model_fields[setting.name]
        assert field.description == setting.description
        assert getattr(settings, setting.name) == setting.machine_default()
    config._check_table()
    changed = [table.Setting(s.name, float if s.name == "port" else s.kind, s.default, s.description, s.above,
                             s.at_least, s.optional, s.choices) for s in table.SETTINGS]
    monkeypatch.setattr(config, "SETTINGS", tuple(changed))
    with pytest.raises(TypeError, match="settings table"):
        config._check_table()
    monkeypatch.setattr(config, "SETTINGS", table.SETTINGS[1:])
    with pytest.raises(TypeError, match="settings table"):
        config._check_table()


def test_settings_bounds_come_from_the_table():
    config = pytest.importorskip("pimech_service.core.config")
    pydantic = pytest.importorskip("pydantic")
    with pytest.raises(pydantic.ValidationError):
        config.Settings(max_queue=-1)  # at_least=0
    assert config.Settings(max_queue=0).max_queue == 0
    with pytest.raises(pydantic.ValidationError):
        config.Settings(workers=0)  # above=0
    with pytest.raises(pydantic.ValidationError):
        config.Settings(log_format="xml")  # choices
