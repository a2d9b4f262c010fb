"""Reading finished runs back: tables, figures, the reproduction table."""
