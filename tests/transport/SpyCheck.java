// What lcm-spy does with our traffic, checked without eyes, on the classpath tools/lcm-spy builds:
//
//   java SpyCheck decode URL SECONDS       every message decoded as lcm-spy decodes it (LCMTypeDatabase
//                                          finds the class by fingerprint, its DataInput constructor reads
//                                          it); per channel "channel <name> <type> <decoded> <errors>", then
//                                          "rgbd <frames> <width>x<height> <first colour pixel> <plugin pixel>"
//   java SpyCheck screenshot URL SECONDS PNG   lcm-spy itself (lcm.spy.Spy.main) in this JVM, and after
//                                          SECONDS a capture of the whole screen (run under xvfb-run)
//
// Like lcm-spy, it keeps the socket's default receive buffer (net.core.rmem_default).

import java.awt.Rectangle;
import java.awt.Robot;
import java.awt.Toolkit;
import java.awt.image.BufferedImage;
import java.io.DataInput;
import java.io.File;
import java.util.Map;
import java.util.TreeMap;

import javax.imageio.ImageIO;

import lcm.lcm.LCM;
import lcm.lcm.LCMDataInputStream;
import lcm.lcm.LCMSubscriber;
import lcm.spy.LCMTypeDatabase;

public class SpyCheck implements LCMSubscriber {
    private final LCMTypeDatabase db = new LCMTypeDatabase();
    private final Map<String, long[]> counts = new TreeMap<>();
    private final Map<String, String> types = new TreeMap<>();
    private long frames = 0;
    private String lastFrame = "none";

    public synchronized void messageReceived(LCM lcm, String channel, LCMDataInputStream ins) {
        long[] c = counts.computeIfAbsent(channel, k -> new long[2]);
        try {
            long fingerprint = ins.readLong();
            ins.reset();
            Class<?> cls = db.getClassByFingerprint(fingerprint);
            if (cls == null) {
                types.put(channel, "undecodable");
                c[1]++;
                return;
            }
            Object o = cls.getConstructor(DataInput.class).newInstance(ins);
            types.put(channel, cls.getName());
            c[0]++;
            if (o instanceof lookaround.rgbd_frame_t) {
                lookaround.rgbd_frame_t f = (lookaround.rgbd_frame_t) o;
                BufferedImage[] im = lookaround_spy.RgbdFramePlugin.images(f);
                int raw = ((f.color_rgb8[0] & 0xff) << 16) | ((f.color_rgb8[1] & 0xff) << 8) | (f.color_rgb8[2] & 0xff);
                int drawn = im[0] == null ? -1 : im[0].getRGB(0, 0) & 0xffffff;
                String depth = im[1] == null ? "none" : im[1].getWidth() + "x" + im[1].getHeight();
                frames++;
                lastFrame = f.width + "x" + f.height + " " + raw + " " + drawn + " depth " + depth;
            }
        } catch (Exception e) {
            types.putIfAbsent(channel, "error " + e);
            c[1]++;
        }
    }

    public static void main(String[] args) throws Exception {
        String url = args[1];
        long millis = (long) (Double.parseDouble(args[2]) * 1000);
        if (args[0].equals("screenshot")) {
            lcm.spy.Spy.main(new String[] {"--lcm-url=" + url});
            Thread.sleep(millis);
            Rectangle screen = new Rectangle(Toolkit.getDefaultToolkit().getScreenSize());
            ImageIO.write(new Robot().createScreenCapture(screen), "png", new File(args[3]));
            System.out.println("screenshot " + args[3]);
            System.exit(0);
        }
        SpyCheck check = new SpyCheck();
        LCM lcm = new LCM(url);
        lcm.subscribeAll(check);
        System.out.println("READY");
        System.out.flush();
        Thread.sleep(millis);
        synchronized (check) {
            for (Map.Entry<String, long[]> e : check.counts.entrySet()) {
                System.out.println("channel " + e.getKey() + " " + check.types.get(e.getKey()) + " "
                    + e.getValue()[0] + " " + e.getValue()[1]);
            }
            System.out.println("rgbd " + check.frames + " " + check.lastFrame);
        }
        System.exit(0);
    }
}
