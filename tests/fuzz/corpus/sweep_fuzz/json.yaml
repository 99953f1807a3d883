{"name": "json", "seeds": 1, "experiments": {"A": null}}
