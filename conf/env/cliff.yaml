# Cliff world (SPEC §5) behind the continuous-action sketch layer (SPEC §2,
# torchrl_sketch.sketch_continuous.ContinuousSketchEnv: "action" = 8 torques, "stop" = 0/1).
name: cliff
n_envs: 64             # ants stepped together (physics batched over n_threads)
rules: null            # paths YAML file; null = the paper's 24 paths (envs/data/cliff.yaml)
tasks: null            # subset of task names to train on; null = all
max_steps: 1000        # env steps of 0.05 s (5 physics steps each, as Ant-v5)
max_subtask_steps: 500 # one segment is 1-3 tiles of 3 m
reward_on: goal        # goal | sketch_end
obs_dtype: float32
n_threads: null        # physics threads; null = every core this process may use
frame_skip: 5
progress_reward: 0.1   # per tile of progress along the path
goal_bonus: 1.0        # reaching the goal tile (terminates)
fall_penalty: 1.0      # torso below fall_height (terminates)
fall_height: -0.25     # metres; tile tops are at 0
ctrl_cost: 0.0         # Ant-v5 uses 0.5
upright_min: null      # cosine of the torso tilt below which the ant has fallen (0 = on its side); null = off
alive_bonus: 0.0       # reward per simulated env step (Ant-v5's healthy reward)
quit_is_failure: false # a sketch ended by STOP short of the goal pays the fall penalty too
quit_penalty: 0.0      # subtracted when the agent's own STOP ends the sketch short of the goal
fall_forfeits_progress: false # a fall also takes back the episode's progress reward (potential-based shaping)
center_cost: 0.0       # shaping towards the path's centre line: -center_cost x the change of the distance to it (tiles)
