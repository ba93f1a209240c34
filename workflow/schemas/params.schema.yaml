$schema: "https://json-schema.org/draft/2020-12/schema"
description: mowm parameters (params.yaml and its overlays). Unknown keys are errors.
type: object
additionalProperties: false
properties:
  base:
    type: object
    additionalProperties: false
    properties:
      seed: {type: integer, minimum: 0}
      profile: {type: string, enum: [default, smoke, paper]}
  sim:
    type: object
    additionalProperties: false
    properties:
      image_size: {type: integer, minimum: 16, maximum: 512}
      gripper_camera: {type: boolean}
      gripper_image_size: {type: integer, minimum: 16, maximum: 512}
      robot_visual: {type: string, enum: [mesh, collision, box]}
  data:
    type: object
    additionalProperties: false
    properties:
      root: {type: string}
      train_scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
      val_scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
      episodes_per_scene: {type: integer, minimum: 1}
      tasks_per_episode: {type: integer, minimum: 1}
      val_episodes_per_scene: {type: integer, minimum: 1}
      workers: {type: integer, minimum: 1}
      ann_window: {type: integer, minimum: 8}
  eval:
    type: object
    additionalProperties: false
    properties:
      ep_len: {type: integer, minimum: 1}
      chain_length: {type: integer, minimum: 1, maximum: 11}
      num_sequences: {type: integer, minimum: 1}
      scene: {type: string, enum: [A, B, C, D]}
      workers: {type: integer, minimum: 1}
      videos: {type: integer, minimum: 0}
      video_size: {type: integer, minimum: 16, maximum: 512}
      sequences_seed: {type: integer, minimum: 0}
  sim_report:
    type: object
    additionalProperties: false
    properties:
      starts: {type: integer, minimum: 1}
      scenes: {type: array, items: {type: string, enum: [A, B, C, D]}, minItems: 1}
  clips:
    type: object
    additionalProperties: false
    properties:
      root: {type: string}
      T: {type: integer, minimum: 1}
      interval: {type: integer, minimum: 1}
      stride: {type: integer, minimum: 1}
      image_size: {type: integer, minimum: 16, maximum: 512}
      chunk: {type: [integer, "null"], minimum: 1}
