"""The public class lists the 3D benchmark presets (protocols/seg3d.toml) are checked against,
copied as their sources print them (each list says where from). Test data only."""

# ScanNet BenchmarkScripts/ScanNet200/scannet200_constants.py (ScanNet/ScanNet @ 520d564):
# VALID_CLASS_IDS_20 / CLASS_LABELS_20; the same lists as 3d_evaluation/evaluate_semantic_label.py
SCANNET20_IDS = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39)
SCANNET20_LABELS = ('wall', 'floor', 'cabinet', 'bed', 'chair', 'sofa', 'table', 'door', 'window',
                    'bookshelf', 'picture', 'counter', 'desk', 'curtain', 'refrigerator',
                    'shower curtain', 'toilet', 'sink', 'bathtub', 'otherfurniture')
# 3d_evaluation/evaluate_semantic_instance.py: CLASS_LABELS / VALID_CLASS_IDS (no wall, floor)
SCANNET20_INSTANCE_IDS = (3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39)

# scannet200_constants.py: VALID_CLASS_IDS_200 / CLASS_LABELS_200; VALID_PANOPTIC_IDS = (1, 3)
SCANNET200_IDS = (
    1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 16, 17, 18, 19, 21, 22, 23, 24, 26, 27, 28, 29,
    31, 32, 33, 34, 35, 36, 38, 39, 40, 41, 42, 44, 45, 46, 47, 48, 49, 50, 51, 52, 54, 55, 56, 57,
    58, 59, 62, 63, 64, 65, 66, 67, 68, 69, 70, 71, 72, 73, 74, 75, 76, 77, 78, 79, 80, 82, 84, 86,
    87, 88, 89, 90, 93, 95, 96, 97, 98, 99, 100, 101, 102, 103, 104, 105, 106, 107, 110, 112, 115,
    116, 118, 120, 121, 122, 125, 128, 130, 131, 132, 134, 136, 138, 139, 140, 141, 145, 148, 154,
    155, 156, 157, 159, 161, 163, 165, 166, 168, 169, 170, 177, 180, 185, 188, 191, 193, 195, 202,
    208, 213, 214, 221, 229, 230, 232, 233, 242, 250, 261, 264, 276, 283, 286, 300, 304, 312, 323,
    325, 331, 342, 356, 370, 392, 395, 399, 408, 417, 488, 540, 562, 570, 572, 581, 609, 748, 776,
    1156, 1163, 1164, 1165, 1166, 1167, 1168, 1169, 1170, 1171, 1172, 1173, 1174, 1175, 1176, 1178,
    1179, 1180, 1181, 1182, 1183, 1184, 1185, 1186, 1187, 1188, 1189, 1190, 1191)
SCANNET200_LABELS = (
    'wall', 'chair', 'floor', 'table', 'door', 'couch', 'cabinet', 'shelf', 'desk', 'office chair',
    'bed', 'pillow', 'sink', 'picture', 'window', 'toilet', 'bookshelf', 'monitor', 'curtain',
    'book', 'armchair', 'coffee table', 'box', 'refrigerator', 'lamp', 'kitchen cabinet', 'towel',
    'clothes', 'tv', 'nightstand', 'counter', 'dresser', 'stool', 'cushion', 'plant', 'ceiling',
    'bathtub', 'end table', 'dining table', 'keyboard', 'bag', 'backpack', 'toilet paper',
    'printer', 'tv stand', 'whiteboard', 'blanket', 'shower curtain', 'trash can', 'closet',
    'stairs', 'microwave', 'stove', 'shoe', 'computer tower', 'bottle', 'bin', 'ottoman', 'bench',
    'board', 'washing machine', 'mirror', 'copier', 'basket', 'sofa chair', 'file cabinet', 'fan',
    'laptop', 'shower', 'paper', 'person', 'paper towel dispenser', 'oven', 'blinds', 'rack',
    'plate', 'blackboard', 'piano', 'suitcase', 'rail', 'radiator', 'recycling bin', 'container',
    'wardrobe', 'soap dispenser', 'telephone', 'bucket', 'clock', 'stand', 'light',
    'laundry basket', 'pipe', 'clothes dryer', 'guitar', 'toilet paper holder', 'seat', 'speaker',
    'column', 'bicycle', 'ladder', 'bathroom stall', 'shower wall', 'cup', 'jacket', 'storage bin',
    'coffee maker', 'dishwasher', 'paper towel roll', 'machine', 'mat', 'windowsill', 'bar',
    'toaster', 'bulletin board', 'ironing board', 'fireplace', 'soap dish', 'kitchen counter',
    'doorframe', 'toilet paper dispenser', 'mini fridge', 'fire extinguisher', 'ball', 'hat',
    'shower curtain rod', 'water cooler', 'paper cutter', 'tray', 'shower door', 'pillar', 'ledge',
    'toaster oven', 'mouse', 'toilet seat cover dispenser', 'furniture', 'cart',
    'storage container', 'scale', 'tissue box', 'light switch', 'crate', 'power outlet',
    'decoration', 'sign', 'projector', 'closet door', 'vacuum cleaner', 'candle', 'plunger',
    'stuffed animal', 'headphones', 'dish rack', 'broom', 'guitar case', 'range hood', 'dustpan',
    'hair dryer', 'water bottle', 'handicap bar', 'purse', 'vent', 'shower floor', 'water pitcher',
    'mailbox', 'bowl', 'paper bag', 'alarm clock', 'music stand', 'projector screen', 'divider',
    'laundry detergent', 'bathroom counter', 'object', 'bathroom vanity', 'closet wall',
    'laundry hamper', 'bathroom stall door', 'ceiling light', 'trash bin', 'dumbbell',
    'stair rail', 'tube', 'bathroom cabinet', 'cd case', 'closet rod', 'coffee kettle',
    'structure', 'shower head', 'keyboard piano', 'case of water bottles', 'coat rack',
    'storage organizer', 'folded chair', 'fire alarm', 'power strip', 'calendar', 'poster',
    'potted plant', 'luggage', 'mattress')
SCANNET200_PANOPTIC_IDS = (1, 3)

# BenchmarkScripts/ScanNet200/scannet200_splits.py (ScanNet/ScanNet @ 520d564)
HEAD = ('tv stand', 'curtain', 'blinds', 'shower curtain', 'bookshelf', 'tv', 'kitchen cabinet',
        'pillow', 'lamp', 'dresser', 'monitor', 'object', 'ceiling', 'board', 'stove',
        'closet wall', 'couch', 'office chair', 'kitchen counter', 'shower', 'closet',
        'doorframe', 'sofa chair', 'mailbox', 'nightstand', 'washing machine', 'picture', 'book',
        'sink', 'recycling bin', 'table', 'backpack', 'shower wall', 'toilet', 'copier',
        'counter', 'stool', 'refrigerator', 'window', 'file cabinet', 'chair', 'wall', 'plant',
        'coffee table', 'stairs', 'armchair', 'cabinet', 'bathroom vanity', 'bathroom stall',
        'mirror', 'blackboard', 'trash can', 'stair rail', 'box', 'towel', 'door', 'clothes',
        'whiteboard', 'bed', 'floor', 'bathtub', 'desk', 'wardrobe', 'clothes dryer', 'radiator',
        'shelf')
COMMON = ("cushion", "end table", "dining table", "keyboard", "bag", "toilet paper", "printer",
          "blanket", "microwave", "shoe", "computer tower", "bottle", "bin", "ottoman", "bench",
          "basket", "fan", "laptop", "person", "paper towel dispenser", "oven", "rack", "piano",
          "suitcase", "rail", "container", "telephone", "stand", "light", "laundry basket",
          "pipe", "seat", "column", "bicycle", "ladder", "jacket", "storage bin", "coffee maker",
          "dishwasher", "machine", "mat", "windowsill", "bulletin board", "fireplace",
          "mini fridge", "water cooler", "shower door", "pillar", "ledge", "furniture", "cart",
          "decoration", "closet door", "vacuum cleaner", "dish rack", "range hood",
          "projector screen", "divider", "bathroom counter", "laundry hamper",
          "bathroom stall door", "ceiling light", "trash bin", "bathroom cabinet", "structure",
          "storage organizer", "potted plant", "mattress")
TAIL = ("paper", "plate", "soap dispenser", "bucket", "clock", "guitar", "toilet paper holder",
        "speaker", "cup", "paper towel roll", "bar", "toaster", "ironing board", "soap dish",
        "toilet paper dispenser", "fire extinguisher", "ball", "hat", "shower curtain rod",
        "paper cutter", "tray", "toaster oven", "mouse", "toilet seat cover dispenser",
        "storage container", "scale", "tissue box", "light switch", "crate", "power outlet",
        "sign", "projector", "candle", "plunger", "stuffed animal", "headphones", "broom",
        "guitar case", "dustpan", "hair dryer", "water bottle", "handicap bar", "purse", "vent",
        "shower floor", "water pitcher", "bowl", "paper bag", "alarm clock", "music stand",
        "laundry detergent", "dumbbell", "tube", "cd case", "closet rod", "coffee kettle",
        "shower head", "keyboard piano", "case of water bottles", "coat rack", "folded chair",
        "fire alarm", "power strip", "calendar", "poster", "luggage")

# OpenScene dataset/label_constants.py (pengsongyou/openscene @ 318bc92): class index i = id i
MATTERPORT_21 = ('wall', 'floor', 'cabinet', 'bed', 'chair', 'sofa', 'table', 'door', 'window',
                 'bookshelf', 'picture', 'counter', 'desk', 'curtain', 'refrigerator',
                 'shower curtain', 'toilet', 'sink', 'bathtub', 'other', 'ceiling')
MATTERPORT_40 = ('wall', 'door', 'ceiling', 'floor', 'picture', 'window', 'chair', 'pillow',
                 'lamp', 'cabinet', 'curtain', 'table', 'plant', 'mirror', 'towel', 'sink',
                 'shelves', 'sofa', 'bed', 'night stand', 'toilet', 'column', 'banister',
                 'stairs', 'stool', 'vase', 'television', 'pot', 'desk', 'box', 'coffee table',
                 'counter', 'bench', 'garbage bin', 'fireplace', 'clothes', 'bathtub', 'book',
                 'air vent', 'faucet')
MATTERPORT_80 = MATTERPORT_40 + (
    'photo', 'toilet paper', 'fan', 'railing', 'sculpture', 'dresser', 'rug', 'ottoman', 'bottle',
    'refridgerator', 'bookshelf', 'wardrobe', 'pipe', 'monitor', 'stand', 'drawer', 'container',
    'light switch', 'purse', 'door way', 'basket', 'chandelier', 'oven', 'clock', 'stove',
    'washing machine', 'shower curtain', 'fire alarm', 'bin', 'chest', 'microwave', 'blinds',
    'bowl', 'tissue box', 'plate', 'tv stand', 'shoe', 'heater', 'headboard', 'bucket')
MATTERPORT_160 = MATTERPORT_80 + (
    'candle', 'flower pot', 'speaker', 'furniture', 'sign', 'air conditioner',
    'fire extinguisher', 'curtain rod', 'floor mat', 'printer', 'telephone', 'blanket', 'handle',
    'shower head', 'soap', 'keyboard', 'thermostat', 'radiator', 'kitchen island', 'paper towel',
    'sheet', 'glass', 'dishwasher', 'cup', 'ladder', 'garage door', 'hat', 'exit sign', 'piano',
    'board', 'rope', 'ball', 'excercise equipment', 'hanger', 'candlestick', 'light', 'scale',
    'bag', 'laptop', 'treadmill', 'guitar', 'display case', 'toilet paper holder', 'bar', 'tray',
    'urn', 'decorative plate', 'pool table', 'jacket', 'bottle of soap', 'water cooler',
    'utensil', 'tea pot', 'stuffed animal', 'paper towel dispenser', 'lamp shade', 'car',
    'toilet brush', 'doll', 'drum', 'whiteboard', 'range hood', 'candelabra', 'toy', 'foot rest',
    'soap dish', 'placemat', 'cleaner', 'computer', 'knob', 'paper', 'projector', 'coat hanger',
    'case', 'pan', 'luggage', 'trinket', 'chimney', 'person', 'alarm')
NUSCENES_16 = ('barrier', 'bicycle', 'bus', 'car', 'construction vehicle', 'motorcycle', 'person',
               'traffic cone', 'trailer', 'truck', 'drivable surface', 'other flat', 'sidewalk',
               'terrain', 'manmade', 'vegetation')

# semantic-kitti-api config/semantic-kitti.yaml (PRBonn/semantic-kitti-api): learning_map_inv,
# class index -> raw id (0 "unlabeled, and others ignored")
SEMANTICKITTI_INV = {1: 10, 2: 11, 3: 15, 4: 18, 5: 20, 6: 30, 7: 31, 8: 32, 9: 40, 10: 44,
                     11: 48, 12: 49, 13: 50, 14: 51, 15: 70, 16: 71, 17: 72, 18: 80, 19: 81}

# SOLE's Replica evaluation (CVRP-SOLE/replica_eval @ 450a194):
# replica_instance_segmentation/replica_constants.py CLASS_LABELS_REPLICA /
# VALID_CLASS_IDS_REPLICA (the same lists as its eval_semantic_instance_orig_replica.py)
REPLICA_LABELS = (
    "basket", "bed", "bench", "bin", "blanket", "blinds", "book", "bottle", "box", "bowl",
    "camera", "cabinet", "candle", "chair", "clock", "cloth", "comforter", "cushion", "desk",
    "desk-organizer", "door", "indoor-plant", "lamp", "monitor", "nightstand", "panel",
    "picture", "pillar", "pillow", "pipe", "plant-stand", "plate", "pot", "sculpture", "shelf",
    "sofa", "stool", "switch", "table", "tablet", "tissue-paper", "tv-screen", "tv-stand",
    "vase", "vent", "wall-plug", "window", "rug")
REPLICA_IDS = (3, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 22, 23, 26, 29, 34, 35, 37,
               44, 47, 52, 54, 56, 59, 60, 61, 62, 63, 64, 65, 70, 71, 76, 78, 79, 80, 82, 83,
               87, 88, 91, 92, 95, 97, 98)
