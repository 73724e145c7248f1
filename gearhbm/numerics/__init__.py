"""Numerical methods: harmonic balance, continuation, Floquet, integration, period-m."""
