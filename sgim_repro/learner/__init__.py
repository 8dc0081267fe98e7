"""The SGIM-ACTS learner core: memory and inverse model, interest regions, selection, strategies."""
