# Jacquard-CL on the free Jacquard sample archive: the ten tasks on 10 real objects, up to 5 views each.
# The archive (Jacquard_Samples.zip from the Jacquard site) unpacks as Jacquard_Samples/Samples/<object>/.
# Build it with:  jcl-gen build jacquard-samples --jacquard-root Jacquard_Samples
# No metadata file is needed: every category names its object by id. Every key: docs/recipes.md.
name: jacquard-cl-samples
version: 1.1.0

source:
  root: null          # the unpacked archive: --jacquard-root or $JACQUARD_ROOT
  metadata: null      # not needed: the categories below list their objects
  depth: perfect      # perfect_depth.tiff (the paper) or stereo_depth.tiff

# The archive's objects are not in the paper's five categories and have no ShapeNet labels, so
# each object is its own category (label order = this list), named by the start of its id.
# Image-wise splits, as the paper: with five views of an object, it is in every split.
categories:
  - {name: 1a9fa4c2, objects: [1a9fa4c269cfcc1b738e43095496b061]}
  - {name: 1d7830c5, objects: [1d7830c5d0322518d95aa859a460a9ec]}
  - {name: "22062595", objects: [2206259551e94d263321831d2245cf06]}
  - {name: 244cc870, objects: [244cc8707720b66bac7e7b41e1ebe3e4]}
  - {name: 2f486fc4, objects: [2f486fc43af412df22ebff72a57eff4]}
  - {name: 357e8e41, objects: [357e8e4114ebc429e1720743367d35c4]}
  - {name: 61921ef7, objects: [61921ef74746301497380cf93ab53c21]}
  - {name: b1f4459e, objects: [b1f4459eae651d4a1e4a40c5ca6a557d]}
  - {name: e35c7e8c, objects: [e35c7e8c9f85cac42a2f0bc2931a19e]}
  - {name: ffe702c0, objects: [ffe702c059d0fe5e6617a7fd9720002b]}

# Every view there is: 5 per object in the archive (50 scenes), fewer in copies that miss some
# (one circulating copy has 48 scenes: an object with 3 views). The build says what it took.
select: {per_category: all, seed: 0}

# Shares of the scenes selected: 30 / 10 / 10 of 50 (three views of each object for training,
# one for validation, one for test); 29 / 10 / 9 of 48, 6 / 2 / 2 of 10 (one view per object).
splits: {train: 0.6, val: 0.2, test: 0.2, group_by: image, seed: 0}

image_size: 224       # the network input of the paper

# Ten tasks, as Figure 3: the same scenes, the same grasps, a new look. Depth is untouched.
tasks:
  - id: T0
    description: wooden planks background (complex)
    seed: 0
    background: {family: wood, rings: 8, turbulence: 0.6, grain: 0.25, planks: 3}
  - id: T1
    description: dim warm light
    seed: 1
    light: {gain: 0.6, gamma: 1.25, temperature: 3200}
  - id: T2
    description: ceramic tiles background
    seed: 2
    background: {family: tiles, count: 5, color: [176, 98, 70], grout: [222, 218, 208], grout_width: 0.08, tint: 0.12}
  - id: T3
    description: marble background
    seed: 3
    background: {family: marble, scale: 1.2, turbulence: 1.0, sharpness: 12}
  - id: T4
    description: fractal noise background
    seed: 4
    background: {family: noise, cells: 3, octaves: 5, persistence: 0.55}
  - id: T5
    description: original Jacquard rendering
    seed: 5
  - id: T6
    description: woven fabric background
    seed: 6
    background: {family: fabric, weave: twill, threads: 40, warp: [52, 72, 128], weft: [176, 178, 170]}
  - id: T7
    description: strong cool directional light from the top left, soft cast shadow
    seed: 7
    light:
      gain: 1.25
      temperature: 9500
      gradient: {direction_deg: 135, strength: 0.45}
      shadow: {offset: [7, 7], blur: 5, opacity: 0.55}
  - id: T8
    description: dark plain background with vignetting (plain)
    seed: 8
    background: {family: plain, color: [46, 44, 54], vignette: 0.45}
  - id: T9
    description: Gaussian blur of the input
    seed: 9
    blur: {sigma: 2.0, depth: false}

# The paper averages over three task orders: the identity, and two seeded permutations
# (tasks sorted by sha256 of "<seed>:<task id>").
orders:
  - [T0, T1, T2, T3, T4, T5, T6, T7, T8, T9]
  - {seed: 1}
  - {seed: 2}
