"""Meta-policies over a skill library (PPO choosing latents or weights); see DESIGN.md."""
