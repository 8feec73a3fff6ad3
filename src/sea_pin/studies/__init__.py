"""Studies built on the engine: experiments, sweeps, design, the paper reproduction."""
