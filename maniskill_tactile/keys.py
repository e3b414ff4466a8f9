"""String constants for observation and dataset keys, with shapes and units.

One place for every name that crosses a module boundary (env observations -> episode -> HDF5 shards ->
DataModule -> model), so producers and consumers cannot drift apart.
"""

# --- env observations -------------------------------------------------------------------------------------------
# obs["sensor_data"][TACTILE_LEFT | TACTILE_RIGHT] -> {RGB: [B,H,W,3] uint8, DEFORMATION: [B,H,W] float32 metres}
TACTILE_LEFT = "tactile_left"
TACTILE_RIGHT = "tactile_right"
TACTILE_SENSORS = (TACTILE_LEFT, TACTILE_RIGHT)
RGB = "rgb"
DEFORMATION = "deformation"
SHEAR = "shear"  # [B,H,W,2] float32 m: in-plane gel displacement (x columns, y rows), with TactileSensorConfig.shear
# obs["sensor_data"][SIDE_CAMERA] -> {"rgb": [B,H,W,3] uint8, "depth": [B,H,W,1] int16 mm (ManiSkill's), "depth_m":
#   [B,H,W] float32 metres}; capture_sample() (what the collection stores) gives "depth" as [B,H,W] float32 metres
SIDE_CAMERA = "side_camera"
# obs["sensor_data"][OVERHEAD_CAMERA] -> {"depth": int16 mm, "depth_m": float32 m} (grasp planning reads
#   capture_overhead_depth(): {"depth": [B,H,W] float32 metres})
OVERHEAD_CAMERA = "overhead_camera"
DEPTH = "depth"
# obs["sensor_data"][camera][DEPTH_M] -> [B,H,W] float32 metres (DEPTH is ManiSkill's int16 mm [B,H,W,1])
DEPTH_M = "depth_m"
# obs["extra"][PAD_FORCES] -> [B,2] float32 newtons, normal force object->pad, (left, right)
PAD_FORCES = "pad_forces"

# --- dataset (HDF5 shard datasets; one row per kept attempt) ---------------------------------------------------
SIDE_RGB = "side_rgb"  # [N,H,W,3] uint8
SIDE_DEPTH = "side_depth"  # [N,H,W] float32, metres from the camera
TACTILE_LEFT_RGB = "tactile_left_rgb"  # [N,h,w,3] uint8
TACTILE_RIGHT_RGB = "tactile_right_rgb"  # [N,h,w,3] uint8
TACTILE_LEFT_DEFORMATION = "tactile_left_deformation"  # [N,h,w] float32 metres
TACTILE_RIGHT_DEFORMATION = "tactile_right_deformation"  # [N,h,w] float32 metres
PAD_FORCE = "pad_force"  # [N,2] float32 newtons (left, right)
HOLD_FORCE = "hold_force"  # [N] float32 newtons: the commanded hold force (EpisodeConfig; the `hold` modality reads it)
GRIPPER_WIDTH = "gripper_width"  # [N] float32 metres between the pads at capture
GRASP = "grasp"  # [N,6] float32: x, y, z (m, world), yaw (rad), width (m), quality
# [N] float32 metres: the horizontal distance from the object's visible centroid in the overhead depth image the
# grasp was planned on to the grasp's closing axis (`Grasp.lever`); NaN where the planner's image was not kept.
# Known before the close, no simulator pose; shards written before it existed lack it
GRASP_LEVER = "grasp_lever"
# where along the object the grasp went (grasp/planner.py, docs/grasps.md); shards written before them lack all three:
GRASP_ALONG = "grasp_along"  # [N] float32 m, signed: `Grasp.along_offset` (NaN: no footprint)
GRASP_HALF_LENGTH = "grasp_half_length"  # [N] float32 m: `Grasp.half_length`, half the footprint's long extent
GRASP_SPREAD = "grasp_spread"  # [N] int8: index into planner.SPREAD_COMPONENTS the position came from (-1: none)
OBJECT_POSE = "object_pose"  # [N,7] float32: xyz + quaternion wxyz (world), at capture
OBJECT_ID = "object_id"  # [N] utf-8 string, catalog id ("005_tomato_soup_can")
MESH_SOURCE = "mesh_source"  # [N] utf-8 string: "maniskill" | "ycb_folder" | "proxy"
SCALE = "scale"  # [N] float32
SEED = "seed"  # [N] int64, the attempt's seed (reproduces it)
LABEL = "label"  # [N] uint8, 1 = object rose >= 80 % of the lift
# the pose-stable label (EpisodeConfig.stable_*): the object's motion RELATIVE TO THE HAND (TCP frame) from the
# capture to the end of the hold at the top of the lift. Shards written before they existed lack all three
HOLD_ROTATION_DEG = "hold_rotation_deg"  # [N] float32 degrees: the angle of the object's rotation in the hand
HOLD_SLIP_MM = "hold_slip_mm"  # [N] float32 millimetres: how far its centre of mass moved in the hand
LABEL_STABLE = "label_stable"  # [N] uint8, 1 = LABEL and rotation < stable_max_rotation and slip < stable_max_slip
# [N] float32 newtons: what a centred two-pad friction grasp needs on each pad, m g / (2 mu) (mu: the pad-object
# static friction PhysX combines, `episode.need_force`); shards written before it existed lack it
NEED_FORCE = "need_force"
# the lift probe (EpisodeConfig.probe_height > 0): a second reading of both pads after a small lift and a short hold,
# before the full lift, with the object hanging in the hand; the same arrays as the capture's under PROBE_PREFIX,
# plus each pad's shear field when the sensor's `shear` is on. Datasets collected without the probe lack them all
PROBE_PREFIX = "probe_"
PROBE_TACTILE_LEFT_RGB = PROBE_PREFIX + TACTILE_LEFT_RGB  # [N,h,w,3] uint8
PROBE_TACTILE_RIGHT_RGB = PROBE_PREFIX + TACTILE_RIGHT_RGB
PROBE_TACTILE_LEFT_DEFORMATION = PROBE_PREFIX + TACTILE_LEFT_DEFORMATION  # [N,h,w] float32 m
PROBE_TACTILE_RIGHT_DEFORMATION = PROBE_PREFIX + TACTILE_RIGHT_DEFORMATION
PROBE_TACTILE_LEFT_SHEAR = PROBE_PREFIX + "tactile_left_shear"  # [N,h,w,2] float32 m (x columns, y rows)
PROBE_TACTILE_RIGHT_SHEAR = PROBE_PREFIX + "tactile_right_shear"
PROBE_PAD_FORCE = PROBE_PREFIX + PAD_FORCE  # [N,2] float32 N (left, right)
LABEL_KEYS = {"lift": LABEL, "stable": LABEL_STABLE}  # what a training run may take as its label, and its dataset key
LABELS = tuple(LABEL_KEYS)
IMAGE_KEYS = (
    SIDE_RGB,
    SIDE_DEPTH,
    TACTILE_LEFT_RGB,
    TACTILE_RIGHT_RGB,
    TACTILE_LEFT_DEFORMATION,
    TACTILE_RIGHT_DEFORMATION,
)

# --- dataset index (index.csv, one row per kept sample) -------------------------------------------------------
INDEX_COLUMNS = ("sample_id", "object_id", "scale", "label", "shard", "row", "seed", "split")

# --- learning modalities -> the dataset keys they read ----------------------------------------------------------
VISION = "vision"
DEPTH_MODALITY = "depth"
TOUCH_LEFT = "touch_left"
TOUCH_RIGHT = "touch_right"
FORCE_MODALITY = "force"  # the measured pad forces (PAD_FORCE, [2] newtons): a vector, not an image
# the commanded hold force (HOLD_FORCE, [1] newtons): what the robot asks its gripper for, known before any reading;
# the measured pad forces scatter around it (a heavy object leans on one pad: 3.7 / 16.3 N at a 5 N command)
HOLD_MODALITY = "hold"
# the lift probe's readings (PROBE_*): the left pad's print (rgb or deformation, as TOUCH_LEFT), its shear field (a
# 2-channel image, [2,h,w] m) and the two pad forces, all taken after the small lift
PROBE_TOUCH_LEFT = "probe_touch_left"
PROBE_SHEAR_LEFT = "probe_shear_left"
PROBE_FORCE_MODALITY = "probe_force"
MODALITIES = (VISION, DEPTH_MODALITY, TOUCH_LEFT, TOUCH_RIGHT, FORCE_MODALITY, HOLD_MODALITY, PROBE_TOUCH_LEFT,
              PROBE_SHEAR_LEFT, PROBE_FORCE_MODALITY)
VECTOR_MODALITIES = (FORCE_MODALITY, HOLD_MODALITY, PROBE_FORCE_MODALITY)
FIELD_MODALITIES = (PROBE_SHEAR_LEFT,)  # images of in-plane vectors: channel 0 = x (columns); a mirror flips its sign

# --- attempt outcomes (one reason per rejected attempt; None/"" = kept) ---------------------------------------
REJECT_MISSED = "missed"  # neither pad touched the object
REJECT_ONE_FINGER = "one_finger"  # only one pad reached the force threshold
REJECT_NO_TACTILE = "no_tactile_signal"  # forces ok but < 100 px deformed by > 0.1 mm on a pad
REJECT_DISTURBED = "disturbed"  # object moved/toppled before the close finished (approach hit it)
REJECT_UNSTABLE = "unstable"  # physics blew up / NaN
REJECT_REASONS = (REJECT_MISSED, REJECT_ONE_FINGER, REJECT_NO_TACTILE, REJECT_DISTURBED, REJECT_UNSTABLE)
