"""The method catalogue (issues 24, 33): every place that names a method is derived from it, and a
method's hyperparameters are declared with it and recorded only in its own runs."""

import dataclasses

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.errors import JclError
from jacquard_cl_gen.cli import main as cli
from jacquard_cl_gen.train import catalogue, config, report
from jacquard_cl_gen.train.catalogue import BUFFER, Hyperparameter, MethodEntry, method_entry
from jacquard_cl_gen.train.config import TrainConfig, TrainError, quick_config, recorded_config

# The paper's Table 1, in its order (the catalogue may hold more methods than these)
PAPER_WITHOUT_MEMORY = ("offline", "finetune", "ewc", "si", "lwf", "podnet")
PAPER_WITH_MEMORY = ("replay", "agem", "lwf-mem", "podnet-mem")
# the fields every config records (the online protocol's only when it is on)
COMMON = {f.name for f in dataclasses.fields(TrainConfig)} - {"hyperparameters"}
COMMON -= set(config.ONLINE_FIELDS) | {"multi_head"}  # written only when on

# What jcl-gen 0.2.0 recorded in every run's config besides the common fields: every method's
# hyperparameters at their defaults
RECORDED_BY_0_2_0 = dict(
    buffer_per_task=20,
    ewc_lambda=1e4,
    ewc_gamma=1.0,
    ewc_fisher_samples=None,
    si_c=1.0,
    si_xi=0.1,
    temperature=2.0,
)


def _in_order(names, among):
    return [n for n in among if n in names] == list(names)


def test_catalogue_holds_the_papers_methods_in_table_order():
    names = [e.name for e in catalogue.CATALOGUE]
    assert len(names) == len(set(names)) and config.METHODS == tuple(names)
    assert _in_order(PAPER_WITHOUT_MEMORY, config.METHODS_WITHOUT_MEMORY)
    assert _in_order(PAPER_WITH_MEMORY, config.METHODS_WITH_MEMORY)
    assert set(config.METHODS_WITH_MEMORY) == {e.name for e in catalogue.CATALOGUE if e.memory}
    assert method_entry("offline").joint and not any(
        method_entry(m).joint for m in PAPER_WITHOUT_MEMORY[1:] + PAPER_WITH_MEMORY
    )


def test_a_config_holds_its_own_methods_hyperparameters_only():
    for entry in catalogue.CATALOGUE:
        run = TrainConfig(method=entry.name)
        assert run.hyperparameters == {h.name: h.default for h in entry.hyperparameters}
        assert set(run.to_dict()) == COMMON | set(run.hyperparameters), entry.name
        assert TrainConfig.from_dict(run.to_dict()) == run
    assert set(TrainConfig(method="finetune").to_dict()) == COMMON
    with pytest.raises(TrainError, match=r"option si_c \(--si-c\) is a hyperparameter of si, not"):
        TrainConfig(method="ewc", hyperparameters={"si_c": 1.0})
    with pytest.raises(TrainError, match="option buffer_per_task .* of replay, agem, lwf-mem"):
        TrainConfig().replace(buffer_per_task=5)
    with pytest.raises(TrainError, match="unknown training option 'strength'"):
        TrainConfig(hyperparameters={"strength": 1.0})


def test_replace_sets_hyperparameters_by_name_and_a_new_method_starts_from_its_defaults():
    ewc = TrainConfig(method="ewc").replace(ewc_lambda=5, epochs=3)
    assert ewc.hyperparameters["ewc_lambda"] == 5.0 and isinstance(
        ewc.hyperparameters["ewc_lambda"], float
    )
    assert ewc.epochs == 3 and ewc.hyperparameters["ewc_gamma"] == 1.0
    si = ewc.replace(method="si")
    assert si.hyperparameters == {"si_c": 1.0, "si_xi": 0.1} and si.epochs == 3
    assert dataclasses.replace(ewc, lr=1.0).hyperparameters == ewc.hyperparameters
    with pytest.raises(TrainError, match="option buffer_per_task must be an integer"):
        TrainConfig(method="replay").replace(buffer_per_task=2.5)


def test_quick_sets_the_quick_values_of_the_methods_own_hyperparameters():
    assert quick_config(TrainConfig(method="ewc")).hyperparameters["ewc_fisher_samples"] == 16
    assert quick_config(TrainConfig(method="si")).hyperparameters == {"si_c": 1.0, "si_xi": 0.1}
    assert set(quick_config(TrainConfig()).to_dict()) == COMMON


@pytest.mark.parametrize("method", config.METHODS)
def test_a_config_recorded_by_0_2_0_reads_as_its_own_methods(method):
    # 0.2.0 wrote every method's values into every run's config (results, weights, checkpoints)
    run = TrainConfig(method=method)
    old = {**run.to_dict(), **RECORDED_BY_0_2_0, **run.hyperparameters}
    assert recorded_config(old) == run.to_dict()
    assert TrainConfig.from_dict(old) == run
    # another method's value, whatever it was, was never part of this run
    changed = {**old, **{k: 7 for k in RECORDED_BY_0_2_0 if k not in run.hyperparameters}}
    assert TrainConfig.from_dict(changed) == run
    assert recorded_config({"method": "not-ours", "x": 1}) == {"method": "not-ours", "x": 1}


def test_every_hyperparameter_has_a_valid_default_and_one_declaration():
    seen = {}
    for entry in catalogue.CATALOGUE:
        for spec in entry.hyperparameters:
            assert spec.check(spec.default) is None, spec.name
            assert seen.setdefault(spec.name, spec) == spec, spec.name
            assert spec.name not in COMMON
        if entry.grid:
            assert entry.hyperparameter(entry.grid).grid == entry.table1_grid != ()
    grids = catalogue.grid_parameters()
    assert (grids["ewc"], grids["si"]) == ("ewc_lambda", "si_c")
    assert not set(grids) & {"offline", "finetune", "lwf", "podnet", *PAPER_WITH_MEMORY}


def _entry(**changes) -> MethodEntry:
    return dataclasses.replace(
        MethodEntry("toy", "Toy", False, "toy:Toy", "a toy", (Hyperparameter("t_a", 1.0, "A."),)),
        **changes,
    )


@pytest.mark.parametrize(
    "changes, needle",
    [
        (dict(memory=True), "a method with memory declares buffer_per_task"),
        (dict(hyperparameters=(BUFFER,)), "a method with memory declares"),
        (dict(plugin="toy.Toy"), "plugin must be 'module:Class'"),
        (
            dict(hyperparameters=(Hyperparameter("t_a", 1.0, "A.", minimum=2),)),
            "default of t_a must be >= 2",
        ),
        (
            dict(hyperparameters=(Hyperparameter("temperature", 3.0, "T."),)),
            "hyperparameter temperature is declared differently by another method",
        ),
        (
            dict(
                hyperparameters=(
                    Hyperparameter("t_a", 1.0, "A.", grid=(1.0,)),
                    Hyperparameter("t_b", 1.0, "B.", grid=(2.0,)),
                )
            ),
            "at most one hyperparameter may have grid values",
        ),
        (dict(task_end_pass=catalogue.TaskEndPass("t_b")), "task_end_pass limit"),
    ],
)
def test_a_contradicting_entry_is_refused_naming_it(changes, needle):
    with pytest.raises(JclError, match=f"train/catalogue.py: method 'toy'.*{needle}"):
        catalogue.check_catalogue(catalogue.CATALOGUE + (_entry(**changes),))
    with pytest.raises(JclError, match="listed twice"):
        catalogue.check_catalogue(catalogue.CATALOGUE + catalogue.CATALOGUE[:1])


def test_task_end_pass_counts_the_capped_images():
    fisher = catalogue.method_entry("ewc").task_end_pass
    assert fisher.images({"ewc_fisher_samples": None}, 40) == 40
    assert fisher.images({"ewc_fisher_samples": 16}, 40) == 16
    assert fisher.images({"ewc_fisher_samples": 16}, 9) == 9
    assert catalogue.TaskEndPass().images({}, 12) == 12


def test_report_labels_and_memory_come_from_the_catalogue():
    for entry in catalogue.CATALOGUE:
        assert report.method_label(entry.name) == entry.label
        assert TrainConfig(method=entry.name).uses_memory is entry.memory
    assert catalogue.method_entry("my-own-method") is None


def test_plugins_are_the_catalogue_classes_and_take_their_hyperparameters():
    pytest.importorskip("torch")
    from jacquard_cl_gen.train.methods import REGISTRY, make_method, plugin_class

    for entry in catalogue.CATALOGUE:
        cls = plugin_class(entry.name)
        assert cls.name == entry.name and REGISTRY[entry.name] is cls
        assert cls.__name__ == entry.plugin.split(":")[1]
        plugin = make_method(TrainConfig(method=entry.name))
        assert (plugin.buffer is not None) is entry.memory and plugin.joint is entry.joint
    ewc = make_method(TrainConfig(method="ewc", hyperparameters={"ewc_lambda": 3.0}))
    assert ewc.ewc_lambda == 3.0
    replay = make_method(TrainConfig(method="replay", hyperparameters={"buffer_per_task": 4}))
    assert replay.buffer.per_task == 4


@pytest.mark.parametrize("spec", catalogue.hyperparameters(), ids=lambda s: s.name)
def test_train_has_an_option_per_hyperparameter(spec):
    out = CliRunner().invoke(cli, ["train", "--help"], terminal_width=200).output
    assert spec.flag in out
    bad = spec.minimum if spec.strict else spec.minimum - 1
    owner = catalogue.methods_with(spec.name)[0]
    with pytest.raises(TrainError, match=f"option {spec.name} must be"):
        TrainConfig(
            method=owner, hyperparameters={spec.name: int(bad) if spec.kind == "int" else bad}
        )


def test_train_help_lists_every_method():
    out = CliRunner().invoke(cli, ["train", "--help"], terminal_width=400).output
    for entry in catalogue.CATALOGUE:
        assert f"{entry.name}: {entry.summary}" in " ".join(out.split())


@pytest.mark.parametrize("method", ["finetune", "ewc", "lwf-mem"])
def test_a_checkpoint_written_by_0_2_0_resumes(method, tmp_path):
    pytest.importorskip("torch")
    from jacquard_cl_gen.train.checkpoint import load_checkpoint, save_checkpoint

    run = quick_config(TrainConfig(method=method))
    old = {**run.to_dict(), **RECORDED_BY_0_2_0, **run.hyperparameters}
    path = tmp_path / "run.ckpt"
    partial = {"rows": {}, "validation": {}, "epochs": []}
    save_checkpoint(path, identity={"config": old, "build": "b"}, done=1, model_state={},
                    method_state={}, partial=partial)  # fmt: skip
    assert load_checkpoint(path, {"config": run.to_dict(), "build": "b"})["done"] == 1
    # the run's own values still decide
    other = run.replace(lr=1e-3).to_dict()
    with pytest.raises(TrainError, match=r"config differs \(option lr: "):
        load_checkpoint(path, {"config": other, "build": "b"})
