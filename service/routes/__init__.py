"""One module per resource; ``service/app.py`` composes them."""
