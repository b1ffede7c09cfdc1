# A quick check of the whole pipeline: a few short, small sequences (about 20 s on 2 CPU cores).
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
compression: zip
flow: {levels: 8, overflow: drop, min_visible_pixels: 1}
