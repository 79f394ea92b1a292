"""``jcl-gen train``: one method, one task order → ``<out>/<method>-order<N>.json``."""
import dataclasses

import click

from ..errors import JclError


def _require_torch():
    """Import the trainer (which imports torch); a one-line error when torch is missing."""
    try:
        from ..train import loop  # noqa: F401  (torch is imported only inside train/)
    except ImportError as exc:
        if exc.name != "torch" and "torch" not in str(exc):
            raise
        raise JclError("jcl-gen train needs PyTorch, which is not installed: "
                       "pip install 'jacquard-cl-gen[train]'") from None


@click.command("train")
@click.argument("build", type=click.Path(exists=True))
@click.option("--method", "-m", required=True, help="offline, finetune, ewc, si, lwf, podnet, "
              "replay, agem, lwf-mem or podnet-mem.")
@click.option("--order", default=0, show_default=True, help="Task order index of the build.")
@click.option("--epochs", type=int, help="Epochs per task [20; --quick: 1].")
@click.option("--size", type=int, help="Network input size in pixels [build size; --quick: 32].")
@click.option("--batch-size", type=int, help="Images per step [8].")
@click.option("--lr", type=float, help="Initial Adam learning rate [5e-5].")
@click.option("--buffer", "buffer_per_task", type=int, help="Memory images per task [20].")
@click.option("--ewc-lambda", type=float, help="Online EWC λ [1e4].")
@click.option("--si-c", type=float, help="SI strength c [1.0].")
@click.option("--grid", help="EWC/SI: comma-separated λ values, chosen by validation.")
@click.option("--grid-epochs", default=2, show_default=True, help="Epochs per task in the grid.")
@click.option("--device", default="auto", show_default=True, help="auto, cpu or cuda[:N].")
@click.option("--seed", default=0, show_default=True)
@click.option("--quick", is_flag=True, help="CPU smoke profile: 32 px, 1 epoch, 16 train / "
              "20 val+test images per task.")
@click.option("--tasks", type=int, help="Only the first K tasks of the order.")
@click.option("--workers", default=0, show_default=True, help="DataLoader workers.")
@click.option("-o", "--out", "out_dir", default="results", show_default=True,
              type=click.Path(file_okay=False), help="Results folder.")
def command(build, method, order, epochs, size, batch_size, lr, buffer_per_task, ewc_lambda,
            si_c, grid, grid_epochs, device, seed, quick, tasks, workers, out_dir):
    """Train the reference GR-ConvNet on BUILD with a continual-learning METHOD.

    Resumes from <out>/.<method>-order<N>.ckpt when a run with the same
    options was interrupted between tasks.
    """
    _require_torch()
    from ..progress import echo
    from ..train.config import TrainConfig, grid_values, quick_config
    config = TrainConfig(method=method, order=order, seed=seed, tasks=tasks)
    if quick:
        config = quick_config(config)
    given = dict(epochs=epochs, size=size, batch_size=batch_size, lr=lr,
                 buffer_per_task=buffer_per_task, ewc_lambda=ewc_lambda, si_c=si_c)
    config = dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None})
    if grid:
        from ..train.grid import grid_search
        result = grid_search(build, config, grid_values(grid), out_dir, grid_epochs=grid_epochs,
                             device=device, workers=workers)
    else:
        from ..train.loop import train_run
        result = train_run(build, config, out_dir, device=device, workers=workers)
    one = result["metrics"]["one_grasp"]
    echo(f"{result['name']}: A1 {100 * one['final_A']:.1f}%"
         + (f", BF1 {100 * one['final_BF']:.1f}%" if one["final_BF"] is not None else "")
         + f", {result['total_seconds']:.1f} s on {result['device']}")
    click.echo(f"{out_dir}/{result['name']}.json")
