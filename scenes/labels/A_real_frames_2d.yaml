# Hand-drawn 2D boxes of the vehicles in the real frames of scene A's camera in ../shared/reference
# (our own labels, drawn by eye on a 50 px grid, about +-10 px; pixels of the 1920x1080 frames):
# x1, y1, x2, y2, type. The parked red car on the left strip (142-222 x 330-398) is a vehicle here: the official
# SVLD-3D labels of this camera label it (every frame of ../shared/reference/svld3d/DATA2021_val_excerpt.txt).
# Used by scripts/demo_real.py to count, on real pixels, how many vehicles a model finds
# (a detection whose enclosing rectangle has 2D IoU >= 0.5 with a box) and how many of its detections stand on
# nothing. `ignore`: the car park on the right (the official labels leave it out) and vehicles too far or too small
# to label surely; a detection on them counts neither way.
# session0_center_000000 is the labelled SVLD-3D frame: its one official label is the white car
# (389, 268, 454, 319) here.
session0_center_000000:
  vehicles:
    - [372, 235, 425, 272, Car]
    - [390, 270, 450, 320, Car]
    - [548, 207, 588, 238, Car]
    - [600, 202, 637, 235, Car]
    - [142, 330, 222, 398, Car]
  ignore:
    - [210, 135, 250, 164]
    - [1700, 380, 1920, 470]
    - [1710, 360, 1870, 440]
session0_center_005213:
  vehicles:
    - [255, 140, 278, 157, Car]
    - [240, 172, 270, 198, Car]
    - [292, 162, 322, 188, Car]
    - [280, 180, 315, 208, Car]
    - [288, 208, 332, 242, Car]
    - [340, 215, 390, 262, Car]
    - [390, 260, 450, 313, Car]
    - [463, 337, 545, 400, Car]
    - [698, 416, 805, 500, Car]
    - [580, 476, 702, 585, Car]
    - [787, 672, 997, 835, Car]
    - [563, 155, 618, 218, Truck]
    - [988, 375, 1078, 425, Car]
    - [1122, 372, 1206, 428, Car]
    - [985, 418, 1098, 490, Car]
    - [142, 330, 222, 398, Car]
  ignore:
    - [165, 135, 190, 152]
    - [510, 125, 550, 160]
    - [1650, 362, 1763, 435]
    - [1790, 385, 1920, 465]
session0_center_005826:
  vehicles:
    - [610, 243, 662, 278, Car]
    - [600, 352, 684, 418, Car]
    - [675, 535, 820, 660, Car]
    - [875, 550, 1022, 660, Car]
    - [142, 330, 222, 398, Car]
  ignore:
    - [1700, 380, 1920, 470]
    - [1710, 360, 1870, 440]
# BrnoCompSpeed's snapshot of the camera (real_frames_sceneA/brno_session0_center_screen.png; never trained on):
# a silver saloon on the far carriageway 35 m out, behind the central guard rail and a sign pole (the only
# far-side car nearer than 60 m in these frames), the dark red car at 107 m, three cars beyond 150 m.
brno_session0_center_screen:
  vehicles:
    - [1524, 676, 1746, 799, Car]
    - [389, 261, 444, 306, Car]
    - [346, 167, 374, 189, Car]
    - [309, 148, 335, 168, Car]
    - [263, 145, 289, 167, Car]
    - [142, 330, 222, 398, Car]
  ignore:
    - [468, 153, 485, 169]
    - [1650, 362, 1763, 435]
    - [1700, 380, 1920, 470]
    - [1710, 360, 1870, 440]
