"""The method catalogue (issue 24): every place that names a method is derived from it."""

import dataclasses

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main as cli
from jacquard_cl_gen.train import catalogue, config, report
from jacquard_cl_gen.train.config import TrainConfig, TrainError


def test_catalogue_names_every_method_once_in_table_order():
    names = [e.name for e in catalogue.CATALOGUE]
    assert len(names) == len(set(names)) == 10
    assert config.METHODS == tuple(names)
    # Table 1: the six without memory first, then the four with memory
    assert config.METHODS_WITHOUT_MEMORY == ("offline", "finetune", "ewc", "si", "lwf", "podnet")
    assert config.METHODS_WITH_MEMORY == ("replay", "agem", "lwf-mem", "podnet-mem")


def test_every_hyperparameter_is_a_config_field_with_a_valid_default():
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    defaults = TrainConfig()
    for spec in catalogue.hyperparameters():
        assert spec.field in fields, spec.field
        assert spec.check(getattr(defaults, spec.field)) is None, spec.field
    for entry in catalogue.CATALOGUE:
        if entry.grid:
            assert entry.grid in {h.field for h in entry.hyperparameters}, entry.name


def test_report_labels_and_memory_come_from_the_catalogue():
    for entry in catalogue.CATALOGUE:
        assert report.LABELS[entry.name] == entry.label
        assert TrainConfig(method=entry.name).uses_memory is entry.memory
    assert catalogue.method_entry("my-own-method") is None


def test_plugins_are_the_catalogue_classes():
    pytest.importorskip("torch")
    from jacquard_cl_gen.train.methods import REGISTRY, plugin_class

    for entry in catalogue.CATALOGUE:
        cls = plugin_class(entry.name)
        assert cls.name == entry.name and REGISTRY[entry.name] is cls
        assert cls.__name__ == entry.plugin.split(":")[1]


@pytest.mark.parametrize("spec", catalogue.hyperparameters(), ids=lambda s: s.field)
def test_train_has_an_option_per_hyperparameter(spec):
    out = CliRunner().invoke(cli, ["train", "--help"], terminal_width=200).output
    assert spec.option in out
    bad = spec.minimum if spec.strict else spec.minimum - 1
    with pytest.raises(TrainError, match=f"option {spec.field} must be"):
        TrainConfig(**{spec.field: int(bad) if spec.kind == "int" else float(bad)})


def test_train_help_lists_every_method():
    out = CliRunner().invoke(cli, ["train", "--help"], terminal_width=400).output
    for entry in catalogue.CATALOGUE:
        assert f"{entry.name}: {entry.summary}" in " ".join(out.split())
