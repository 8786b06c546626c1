# The CMU motion-capture skeleton (the cgspeed/Hahne BVH conversion of mocap.cs.cmu.edu: 31 joints, ROOT Hips) mapped
# to the human23 model. Format and method: docs/motion_truth.md. Joint names are the BVH's; an End Site is
# "<parent>_End". The BVH joint whose global orientation drives a segment is the one whose bone the segment is: a
# BVH joint's rotation turns the bone from it to its child.
format_version: 1
name: cmu_to_human23
description: >-
  CMU (cgspeed BVH) to human23. The lumbar spine has two CMU bones for three human23 segments (L3 is interpolated);
  the neck has two CMU bones for one segment (their halfway rotation); hands, feet and toes map one to one, fingers
  and thumbs are not used.
model: human23

source:
  length_unit_m: 0.0564444   # m per CMU unit (the cgspeed conversion; ../shared/data/README.md)
  up_axis: y                 # BVH: Y up. G (NWU) = (W.z, W.x, W.y); the subject faces W.z in the T-pose
  calibration_frame: 0       # frame 0 of every cgspeed clip is a T-pose
  motion_start_frame: 1      # the motion starts at frame 1 (truth t = 0)
  # The body height from the hip centres' height above the lower toe tip at frame 0 (legs straight) over the model's
  # hip height ratio (human23: 0.530, Winter). Not from Head_End: the cgspeed conversion drops the CMU thorax bone
  # (Spine1 to Neck has length 0), which puts the head top ~10 cm too low (1.47 m instead of ~1.64 m for subject 02).
  height_from: hip_height
  # The floor from the motion, not from frame 0: frame 0 carries the root position of frame 1, mid-stride, so the
  # straight T-pose legs of frame 0 reach ~7 cm below the real floor. The CMU floors are also tilted against the
  # capture's vertical (cmu_02_01: the stance sole rises 5 cm over the walk, 0.96 deg): the plane of the stance feet
  # is levelled and put at z = 0; on stairs, uneven ground or too little travel this falls back to the lowest heel
  # or toe over the clip (lowest_in_motion) with a warning (docs/motion_truth.md, "The floor").
  floor_from: stance_plane

# The model's pose at the calibration frame: the reference pose (arms beside the body) with the upper arms abducted
# 90 deg at the glenohumeral joint; forearms and hands continue the upper arm (palms down). Right abduction is a
# negative rotation about the segment X (forward) axis, left a positive one (docs/model_format.md, "Signs").
calibration_pose:
  name: t_pose
  rotations:
    RightUpperArm: {axis: [1, 0, 0], angle_deg: -90}
    LeftUpperArm: {axis: [1, 0, 0], angle_deg: 90}

# Source points that measure the subject at the calibration frame.
landmarks:
  head_top: Head_End                              # top of the CMU head bone (not used: height_from hip_height)
  floor: [LeftToeBase_End, RightToeBase_End]      # toe tips: the lower one is the floor
  # arm span, finger tip to finger tip in the T-pose (cmu_01_01's conversion names the finger bones LFingers, RFingers)
  finger_tips: [[LeftHandIndex1_End, LFingers_End], [RightHandIndex1_End, RFingers_End]]
  hip_centres: [LeftUpLeg, RightUpLeg]            # the hip joint centres: human23's Pelvis origin is their midpoint
  left: [LeftUpLeg, LeftArm]                      # heading: (left hip + left shoulder) - (right hip + right shoulder)
  right: [RightUpLeg, RightArm]                   # points to the subject's left

# The same measurements on the model.
model_landmarks:
  floor: [RightHeel, LeftHeel, RightToeTip, LeftToeTip]
  finger_tips: [LeftFingerTip, RightFingerTip]

# human23 segment: CMU joint (or a slerp of two joints' global orientations, fraction 0 = the first).
segments:
  Pelvis: Hips                                         # the root: its position places the model
  L5: LowerBack                                        # CMU lowerback bone (Hips to Spine)
  L3: {slerp: [LowerBack, Spine], fraction: 0.5}       # no CMU bone: halfway between lowerback and upperback
  T12: Spine                                           # CMU upperback bone (Spine to Spine1)
  T8: Spine1                                           # CMU thorax (a zero-length bone in this conversion)
  Neck: {slerp: [Neck, Neck1], fraction: 0.5}          # CMU lowerneck and upperneck together form the neck
  Head: Head
  RightShoulder: RightShoulder                         # CMU rclavicle
  RightUpperArm: RightArm                              # rhumerus
  RightForeArm: RightForeArm                           # rradius
  RightHand: RightHand                                 # rwrist/rhand
  LeftShoulder: LeftShoulder
  LeftUpperArm: LeftArm
  LeftForeArm: LeftForeArm
  LeftHand: LeftHand
  RightUpperLeg: RightUpLeg                            # rfemur
  RightLowerLeg: RightLeg                              # rtibia
  RightFoot: RightFoot                                 # rfoot
  RightToe: RightToeBase                               # rtoes
  LeftUpperLeg: LeftUpLeg
  LeftLowerLeg: LeftLeg
  LeftFoot: LeftFoot
  LeftToe: LeftToeBase
