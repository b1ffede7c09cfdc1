# A quick check of the whole pipeline: a few short, small sequences (about 18 s on 2 CPU cores with --jobs 2).
format: asdflow-split/1
name: mini
seed: 7
sequences: 4
frames: 6
cameras: [front, back]
resolution: 320x180
source: town
direction: forward
shard_size: 64MB
compression: zstd           # lossless EXR: zstd (default, smaller and faster) or zip (every OpenEXR reader)
layout: boxed              # each level in its objects' box (default), or single (one part, full frame)
flow: {levels: 8, overflow: drop, min_visible_pixels: 1}
