"""What RAFT's ``KITTI`` and ``MpiSintel`` data sets (princeton-vl/RAFT, ``core/datasets.py``)
read, written out from their documented behaviour so the export test needs no third-party code:

* KITTI: images ``{root}/{split}/image_2/*_10.png`` and ``*_11.png`` (sorted, paired), flows
  ``{root}/{split}/flow_occ/*_10.png``; a flow PNG read with OpenCV (any depth, colour), BGR turned
  to RGB, ``flow = (RG - 2^15) / 64``, ``valid = B``; ``extra_info`` the image's file name.
* MpiSintel: for every scene folder of ``{root}/{split}/{dstype}`` (file-system order), images
  ``{root}/{split}/{dstype}/{scene}/*.png`` (sorted; consecutive pairs), flows
  ``{root}/{split}/flow/{scene}/*.flo`` (sorted); valid where |u| < 1000 and |v| < 1000;
  ``extra_info`` = (scene, index of the pair).
* Both return (img1, img2, flow, valid) as torch tensors: images (3, H, W) float, flow (2, H, W)
  float, valid (H, W) float.

The real classes can be run on the same exports: set ``ASDFLOW_RAFT_CORE`` to a checkout's
``core/`` folder (see tests/test_export_raft.py).
"""
from __future__ import annotations

import os
import os.path as osp
from glob import glob

import cv2
import numpy as np
import torch


def read_flo(path) -> np.ndarray:
    with open(path, "rb") as f:
        magic = np.fromfile(f, np.float32, count=1)[0]
        assert magic == 202021.25, f"{path}: bad .flo magic {magic}"
        w, h = (int(x) for x in np.fromfile(f, np.int32, count=2))
        return np.fromfile(f, np.float32, count=2 * w * h).reshape(h, w, 2)


def read_kitti_flow(path) -> tuple[np.ndarray, np.ndarray]:
    flow = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_COLOR)[:, :, ::-1].astype(np.float32)
    return (flow[:, :, :2] - 2 ** 15) / 64.0, flow[:, :, 2]


def read_image(path) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1]


class _Pairs:
    sparse = False

    def __len__(self):
        return len(self.image_list)

    def __getitem__(self, i):
        img1, img2 = (read_image(p) for p in self.image_list[i])
        if self.sparse:
            flow, valid = read_kitti_flow(self.flow_list[i])
        else:
            flow = read_flo(self.flow_list[i])
            valid = ((np.abs(flow[..., 0]) < 1000) & (np.abs(flow[..., 1]) < 1000)).astype(np.float32)
        as_t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1).float()   # noqa: E731
        return as_t(img1), as_t(img2), as_t(flow), torch.from_numpy(np.asarray(valid, np.float32))


class KITTI(_Pairs):
    sparse = True

    def __init__(self, aug_params=None, split="training", root="datasets/KITTI"):
        root = osp.join(root, split)
        images1 = sorted(glob(osp.join(root, "image_2/*_10.png")))
        images2 = sorted(glob(osp.join(root, "image_2/*_11.png")))
        self.extra_info = [[p.split("/")[-1]] for p in images1]
        self.image_list = [[a, b] for a, b in zip(images1, images2)]
        self.flow_list = sorted(glob(osp.join(root, "flow_occ/*_10.png"))) if split == "training" else []


class MpiSintel(_Pairs):
    def __init__(self, aug_params=None, split="training", root="datasets/Sintel", dstype="clean"):
        flow_root, image_root = osp.join(root, split, "flow"), osp.join(root, split, dstype)
        self.image_list, self.flow_list, self.extra_info = [], [], []
        for scene in os.listdir(image_root):              # RAFT's order: whatever the file system gives
            images = sorted(glob(osp.join(image_root, scene, "*.png")))
            for i in range(len(images) - 1):
                self.image_list.append([images[i], images[i + 1]])
                self.extra_info.append((scene, i))
            self.flow_list += sorted(glob(osp.join(flow_root, scene, "*.flo")))
