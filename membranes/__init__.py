"""Triangulated spring-network membranes (cell and nucleus) and their force models (kind ``membrane_model``)."""
