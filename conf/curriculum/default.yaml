# Algorithm 2: length bound + weighting by 1 - r_hat (+0.01).
length_bound: true
weighting: true
r_good: 0.8
window: 200          # recent episodes per task behind r_hat
min_episodes: 50     # episodes an active task needs before l_max can grow
