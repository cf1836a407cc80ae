# Ablation (imitation, then PPO): clone the re-planning continuation planner from 20 000
# demonstration steps (actor mean and critic, rollrl.training.imitation), then fine-tune with
# PPO as plateball_tight.yaml does.  1.5 M PPO steps: compare its learning curve with the
# PPO-from-scratch run at the same steps (metrics.csv of both).
inherit: plateball_tight.yaml
name: plateball-tight-imitation
imitation:  # 64 envs, 20 epochs, batch 256, lr 1e-3: ImitationConfig's defaults
  demo_steps: 20000
  planner: {method: continuation, mode: replan, horizon_steps: 20, replan_every: 5}
train:
  total_timesteps: 1500000
