fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let c = shell_proc::contact::ContactParams {
        radius: a[6],
        stiffness: a[7],
        exclude: 0.1,
    };
    let r = shell_proc::verify::valve_closure(
        a[0] as usize,
        a[1] as usize,
        a[8],
        a[2],
        a[3],
        a[4],
        a[5],
        c,
    );
    println!("{r:?}");
}
