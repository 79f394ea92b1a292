# Jacquard-CL, NIC-style: every task brings a new category in a new rendering (new classes and a
# new domain at once, after CORe50's New Instances and Classes); no task id is given.
# Paper scale: jcl-gen build nic --sample (demo); --sample tiny in seconds
name: jacquard-cl-nic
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
  type: nic
  task_labels: {train: false, test: false}

# The renderings are those of tiny.yaml's T5 (original), T0, T1, T3 and T6.
tasks:
  - id: airplane-original
    description: airplanes, original rendering
    seed: 5
    scenes: {categories: [airplane]}
  - id: desk-lamp-wood
    description: desk lamps on wooden planks
    seed: 0
    scenes: {categories: [desk lamp]}
    background: {family: wood, rings: 8, turbulence: 0.6, grain: 0.25, planks: 3}
  - id: bowl-dim-light
    description: bowls in dim warm light
    seed: 1
    scenes: {categories: [bowl]}
    light: {gain: 0.6, gamma: 1.25, temperature: 3200}
  - id: soda-can-marble
    description: soda cans on marble
    seed: 3
    scenes: {categories: [soda can]}
    background: {family: marble, scale: 1.2, turbulence: 1.0, sharpness: 12}
  - id: pencil-fabric
    description: pencils on woven fabric
    seed: 6
    scenes: {categories: [pencil]}
    background: {family: fabric, weave: twill, threads: 40, warp: [52, 72, 128], weft: [176, 178, 170]}
