import click

@click.group()
def main():
    """snapbench"""
