"""Parameters, launch file, launcher and bag recorder of the CTR stack."""
