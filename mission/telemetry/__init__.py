"""The flight log: its layout (topics), the MCAP writer and reader, and the JSON schemas of its channels."""
