# Jacquard-CL, object-incremental: the same five categories in every task, but each task brings
# other objects: the selected objects of each category are dealt into two disjoint groups, one
# per task (a New Instances scenario of new objects rather than new renderings).
# Paper scale: jcl-gen build object-incremental --sample (demo); --sample tiny in seconds
name: jacquard-cl-object-incremental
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
  type: object-incremental
  task_labels: {train: false, test: false}
  object_groups: {count: 2, seed: 0}

tasks:
  - {id: objects-0, description: "first object group, original rendering", seed: 0, scenes: {object_groups: [0]}}
  - {id: objects-1, description: "second object group, original rendering", seed: 1, scenes: {object_groups: [1]}}
