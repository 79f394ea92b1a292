"""Regenerate the operation previews embedded in docs/recipes.md (docs/img/ops-<name>.png).

Renders one scene of the synthetic sample (made in memory, nothing downloaded)
through every task of recipes/default.yaml at 224 px. Run from the repository root:

    python docs/make_op_images.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2

from jacquard_cl_gen.recipe import load_recipe
from jacquard_cl_gen.render import prepare_scene, render_task
from jacquard_cl_gen.sample import catalog, scene

ROOT = Path(__file__).resolve().parent.parent
NAMES = {
    "T0": "wood",
    "T1": "light-dim-warm",
    "T2": "tiles",
    "T3": "marble",
    "T4": "noise",
    "T5": "original",
    "T6": "fabric",
    "T7": "light-cool-directional",
    "T8": "plain",
    "T9": "blur",
}


def main(category: str = "desk_lamp", scene_index: int = 1) -> None:
    recipe = load_recipe(ROOT / "recipes" / "default.yaml")
    spec = next(o for o in catalog.plan_objects("tiny", 0) if o.category.key == category)
    images = scene.render(spec, scene_index)
    prepared = prepare_scene(images.rgb, images.perfect_depth, images.mask, recipe.image_size)
    sample_id = f"{spec.object_id}/{scene_index}"
    out = ROOT / "docs" / "img"
    out.mkdir(parents=True, exist_ok=True)
    for task in recipe.tasks:
        rgb, _ = render_task(task, prepared, sample_id)
        target = out / f"ops-{NAMES.get(task.id, task.id)}.png"
        temp = target.with_suffix(".tmp.png")
        cv2.imwrite(
            str(temp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]
        )
        temp.replace(target)
        print(target.relative_to(ROOT))


if __name__ == "__main__":
    main(*sys.argv[1:2])
