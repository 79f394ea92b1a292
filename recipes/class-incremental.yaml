# Jacquard-CL, class-incremental: the five categories arrive one per task, in the original
# rendering; earlier categories do not come back, and no task id is given (van de Ven & Tolias
# 2019; CORe50 NC).
# Paper scale: jcl-gen build class-incremental --sample (demo); --sample tiny in seconds
name: jacquard-cl-class-incremental
# Every key is described in docs/recipes.md; the scenarios in docs/scenarios.md.
version: 2.0.0

source:
  root: null          # the Jacquard release: --jacquard-root or $JACQUARD_ROOT
  metadata: null      # ShapeNetSem metadata.csv: --metadata or $SHAPENET_METADATA
  depth: perfect

# The paper's five categories, in label order (label 0 = airplane).
categories:
  - {name: airplane,  synsets: ["02691156"],             labels: [Airplane]}
  - {name: desk lamp, synsets: ["03636649", "04380533"], labels: [DeskLamp]}
  - {name: bowl,      synsets: ["02880940"],             labels: [Bowl]}
  - {name: soda can,  synsets: ["04255586"],             labels: [SodaCan]}
  - {name: pencil,    synsets: ["03908204"],             labels: [Pencil]}

# The paper's scale: 130 scenes per category (650 on the demo sample), or all a category has
# (the 10 of the tiny sample: 50 in all), split 64 / 16 / 20 % over the whole selection (the
# paper's 416 / 104 / 130 of 650; 32 / 8 / 10 of 50): a scene keeps its split in whichever task
# holds it.
select: {per_category: {at_most: 130}, seed: 0}
splits: {train: 0.64, val: 0.16, test: 0.2, group_by: image, seed: 0}

image_size: 224       # the network input of the paper (GR-ConvNet at 224 x 224)

scenario:
  type: class-incremental
  task_labels: {train: false, test: false}

tasks:
  - {id: airplane, description: "airplanes, original rendering", seed: 0, scenes: {categories: [airplane]}}
  - {id: desk-lamp, description: "desk lamps, original rendering", seed: 1, scenes: {categories: [desk lamp]}}
  - {id: bowl, description: "bowls, original rendering", seed: 2, scenes: {categories: [bowl]}}
  - {id: soda-can, description: "soda cans, original rendering", seed: 3, scenes: {categories: [soda can]}}
  - {id: pencil, description: "pencils, original rendering", seed: 4, scenes: {categories: [pencil]}}
