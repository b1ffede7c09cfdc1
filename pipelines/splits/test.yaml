# The paper's test split (AmodalSynthDrive: 105 train / 15 val / 30 test sequences, 4 cameras, 1920x1080).
# Sequence i's seed is SeedSequence([seed, i]): any one sequence can be rebuilt alone
# (asdflow-gt build-split pipelines/splits/test.yaml --out DATA --sequences i).
format: asdflow-split/1
name: test
seed: 3003
sequences: 30
frames: 100
cameras: [front, back, left, right]
resolution: 1920x1080
source: town
direction: forward
shard_size: 1GB
compression: zstd           # lossless EXR: zstd (default, smaller and faster) or zip (every OpenEXR reader)
layout: boxed              # each level in its objects' box (default), or single (one part, full frame)
flow: {levels: 8, overflow: drop, min_visible_pixels: 1}
