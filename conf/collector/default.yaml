frames_per_batch: 2000   # D transitions per update
max_updates: null
max_frames: null
max_episodes: 4000000
max_minutes: null
